"""The README and docs/ stay true to the code: every `mpbench ...` command they show names a real
subcommand (its `--help` runs), and every relative link they hold resolves to a file (and, with
an anchor, to a heading of that file)."""

from __future__ import annotations

import argparse
import importlib.util
import re
from functools import cache
from pathlib import Path

import pytest

from mpbench.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
PAGES = (ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")))
#: A fenced code block, and an inline code span (which may wrap across lines).
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.M | re.S)
SPAN = re.compile(r"`([^`\n]+(?:\n[^`\n]+)?)`")
#: `mpbench SUB [SUB2]`, as a command: at the start, or after a space, `/` (`.venv/bin/`) or `(`.
COMMAND = re.compile(r"(?:^|[\s/(])mpbench ([a-z][\w-]*)(?: ([a-z][\w-]*))?", re.M)
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
#: `-m mpbench.a.b`: a module run as a script, or a package and a placeholder (`.NAME`).
SCRIPT = re.compile(r"-m (mpbench(?:\.[a-z_0-9]+)*)(\.[A-Z]+)?")


def _code(text: str) -> list[str]:
    """The code of a Markdown page: its fenced blocks, then the inline spans outside them."""
    blocks = FENCE.findall(text)
    return blocks + SPAN.findall(FENCE.sub("", text))


@cache
def _nested() -> dict[str, set[str]]:
    """Each subcommand that has subcommands of its own (`data info`), with their names."""
    top = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    out = {}
    for name, sub in top.choices.items():
        for action in sub._actions:
            if isinstance(action, argparse._SubParsersAction):
                out[name] = set(action.choices)
    return out


def _commands() -> dict[tuple[str, ...], str]:
    """Each distinct command the pages show (`("run",)`, `("data", "info")`), with a page."""
    found: dict[tuple[str, ...], str] = {}
    for page in PAGES:
        for code in _code(page.read_text()):
            for sub, second in COMMAND.findall(code):
                key = (sub, second) if second and sub in _nested() else (sub,)
                found.setdefault(key, page.relative_to(ROOT).as_posix())
    return found


def test_the_pages_show_commands():
    found = {key[0] for key in _commands()}
    assert {"run", "score", "predict", "train", "table", "data", "cache"} <= found


@pytest.mark.parametrize("command", sorted(_commands()), ids=" ".join)
def test_a_command_the_pages_show_is_real(command, capsys):
    with pytest.raises(SystemExit) as stop:
        main([*command, "--help"])
    assert stop.value.code == 0, f"{_commands()[command]}: `mpbench {' '.join(command)}` fails"
    assert "usage: mpbench" in capsys.readouterr().out


def test_every_module_run_as_a_script_exists():
    pages = [code for page in PAGES for code in _code(page.read_text())]
    modules = {(m, bool(placeholder)) for code in pages for m, placeholder in SCRIPT.findall(code)}
    assert ("mpbench.bench.paper_table2", False) in modules
    for module, placeholder in sorted(modules):
        spec = importlib.util.find_spec(module)
        assert spec is not None, f"the docs run `python -m {module}`, which does not exist"
        if spec.submodule_search_locations and not placeholder:  # a package runs as __main__
            assert importlib.util.find_spec(f"{module}.__main__"), f"{module} has no __main__"


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", text, re.M)}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(page):
    for target in LINK.findall(FENCE.sub("", page.read_text())):
        if re.match(r"[a-z]+:", target):
            continue  # https:, mailto:
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        assert file.exists(), f"{page.name} links to {target}, which does not exist"
        if anchor and file.suffix == ".md":
            assert anchor in _anchors(file), f"{page.name} links to {target}: no such heading"


def test_anchors_are_githubs_and_a_missing_one_is_missing():
    assert _slug("The paper's Table 2, measured") == "the-papers-table-2-measured"
    assert "the-papers-table-2-measured" in _anchors(ROOT / "docs" / "cost.md")
    assert "no-such-heading" not in _anchors(ROOT / "docs" / "cost.md")


def test_a_command_that_does_not_exist_fails_its_help(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["no-such-command", "--help"])
    assert stop.value.code != 0
