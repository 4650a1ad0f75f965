"""Paths as outputs show them: relative to the repository, never a builder's absolute folders.

What mpbench writes for readers (run files, tables' captions and commands, the benchmarks'
results) names a path under the repository relative to it (`mpbench/models/checkpoints/...`),
one under the shared data beside it as `../shared/...`, and any other by a placeholder a reader
substitutes: the option that gave it (`--checkpoints /x/y` -> `$CHECKPOINTS`, a path under it
`$CHECKPOINTS/...`), the temporary folder `$TMPDIR`, the home folder `$HOME`. `legend` says
what each placeholder in a text stands for. Only the text shown changes: the code keeps using
the real paths.
"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import sys
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
SHARED_ROOT = REPO_ROOT.parent / "shared"
SHARED_SHOWN = "../shared"  #: the shared data, as the repository sees it
TMPDIR, HOME = "$TMPDIR", "$HOME"
#: What the fixed placeholders stand for.
FIXED_MEANINGS = {
    TMPDIR: "the system's temporary folder",
    HOME: "the home folder of whoever ran it",
}
#: An absolute path in a text: a '/' that does not follow a word, a dot, a slash or '~' and
#: does not start '//' (URLs), up to a space, quote, backtick or bracket.
_ABSOLUTE = re.compile(r"(?<![\w.~$/\\])/(?!/)[^\s'\"`|,;()\[\]{}<>]*")
_PLACEHOLDER = re.compile(r"\$[A-Z][A-Z0-9_]*")


def placeholder(option: str) -> str:
    """The placeholder of a path-valued option: '--checkpoints' -> '$CHECKPOINTS'."""
    return "$" + option.lstrip("-").upper().replace("-", "_")


def _spellings(folder: str) -> list[str]:
    """`folder` as given and resolved (symlinks followed), without a trailing slash."""
    out = [folder.rstrip("/") or "/"]
    with contextlib.suppress(OSError):
        out.append(str(Path(folder).resolve()))
    return list(dict.fromkeys(out))


def _roots(named: Mapping[str, str]) -> list[tuple[str, str]]:
    """(absolute folder, how it is shown), longest first: the repository, the shared data,
    the named folders, the temporary and home folders."""
    pairs = [(str(REPO_ROOT), ""), (str(SHARED_ROOT), SHARED_SHOWN)]
    pairs += [(f, name) for name, folder in named.items() for f in _spellings(folder)]
    pairs += [(f, TMPDIR) for f in _spellings(tempfile.gettempdir())]
    home = os.path.expanduser("~")
    if home not in ("/", "~"):
        pairs += [(f, HOME) for f in _spellings(home)]
    return sorted(set(pairs), key=lambda p: -len(p[0]))


def _outside(value: str) -> str | None:
    """The absolute path an option's value names outside the repository and the shared data
    (after a 'scheme:' such as av1:), or None."""
    path = value.partition(":")[2] if re.match(r"^\w+:/", value) else value
    if not path.startswith("/"):
        return None
    shown = _show(path, {})
    return path if shown.startswith("/") else None


def placeholders_of(argv: Sequence[str]) -> dict[str, str]:
    """Placeholder -> folder for each option of `argv` whose value is an absolute path outside
    the repository and the shared data (`--out /x` and `--out=/x` alike); a file's folder
    stands for it when the value is a file (`--checkpoint /x/a.pt` -> `$CHECKPOINT/a.pt`)."""
    found: dict[str, str] = {}
    words = list(argv)
    for i, word in enumerate(words):
        if not word.startswith("--"):
            continue
        option, eq, value = word.partition("=")
        if not eq:
            value = words[i + 1] if i + 1 < len(words) else ""
        path = _outside(value)
        if path is None:
            continue
        folder = str(Path(path).parent) if Path(path).suffix else path
        found.setdefault(placeholder(option), folder)
    return found


def process_placeholders() -> dict[str, str]:
    """The placeholders of this process's own command line."""
    return placeholders_of(sys.argv[1:])


def _show(path: str, named: Mapping[str, str]) -> str:
    for root, shown in _roots(named):
        if path == root or path.startswith(root.rstrip("/") + "/"):
            rest = path[len(root) :].lstrip("/")
            if not shown:
                return rest or "."
            return f"{shown}/{rest}" if rest else shown
    return path


def shown_path(path: str | Path, named: Mapping[str, str] | None = None) -> str:
    """`path` as outputs show it (module docstring); `named`: placeholder -> folder (default:
    this process's options). A relative path, or one no root holds, is kept as it is."""
    text = str(path)
    if not text.startswith("/"):
        return text
    return _show(text, process_placeholders() if named is None else named)


def shown_text(text: str, named: Mapping[str, str] | None = None) -> str:
    """`text` with every absolute path in it shown (`shown_path`), the rest untouched."""
    names = process_placeholders() if named is None else named
    return _ABSOLUTE.sub(lambda m: _show(m.group(), names), text)


def shown_tex(text: str, named: Mapping[str, str] | None = None) -> str:
    """`shown_text` for LaTeX: a placeholder is escaped (`\\$CHECKPOINTS`) but in comment
    lines, which LaTeX does not read."""
    names = process_placeholders() if named is None else named

    def line(text: str) -> str:
        if text.lstrip().startswith("%"):
            return shown_text(text, names)
        return _ABSOLUTE.sub(lambda m: re.sub(r"^\$", r"\\$", _show(m.group(), names)), text)

    return "".join(line(part) for part in text.splitlines(keepends=True))


def shown_output(name: str, text: str, named: Mapping[str, str] | None = None) -> str:
    """The text of an output file `name`, its paths shown (`shown_tex` for .tex)."""
    return shown_tex(text, named) if name.endswith(".tex") else shown_text(text, named)


def shown_command(argv: Sequence[str]) -> str:
    """A command line as a reader would type it, its paths shown with the placeholders of its
    own options (`placeholders_of`)."""
    named = {**process_placeholders(), **placeholders_of(argv)}
    return shown_text(shlex.join(argv), named)


def shown_json(value, named: Mapping[str, str] | None = None):
    """A JSON-ready value with `shown_text` applied to every string in it (keys kept)."""
    names = process_placeholders() if named is None else named
    if isinstance(value, str):
        return shown_text(value, names)
    if isinstance(value, dict):
        return {k: shown_json(v, names) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [shown_json(v, names) for v in value]
    return value


def legend(texts: Iterable[str]) -> list[str]:
    """One line per placeholder the texts use: what it stands for."""
    used = sorted({m for t in texts for m in _PLACEHOLDER.findall(t)})
    return [
        f"`{name}`: {FIXED_MEANINGS.get(name) or _meaning(name)}, for a reader to substitute"
        for name in used
    ]


def _meaning(name: str) -> str:
    option = "--" + name[1:].lower().replace("_", "-")
    return f"the path given as {option}, outside the repository"
