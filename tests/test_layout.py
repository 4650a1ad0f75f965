"""The layout table (docs/layout.md) is true to the tree: every package it names exists, every
package of `mpbench/` is named, and the top of `mpbench/` holds packages, not loose modules."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The only modules at the top of mpbench/: the package's face and `python -m mpbench`.
TOP_MODULES = {"__init__.py", "__main__.py"}


def _layout_rows() -> dict[str, str]:
    text = (ROOT / "docs" / "layout.md").read_text()
    section = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `([^`]+/)` \| (.+) \|$", section, re.M)
    return dict(rows)


def test_the_layout_table_names_every_package_and_only_real_ones():
    rows = _layout_rows()
    assert rows, "no layout table in docs/layout.md"
    for folder in rows:
        assert (ROOT / folder).is_dir(), f"docs/layout.md names {folder}, which does not exist"
    packages = {
        f"mpbench/{p.name}/" for p in (ROOT / "mpbench").iterdir() if (p / "__init__.py").exists()
    }
    assert packages - set(rows) == set(), "packages missing from docs/layout.md"


def test_the_files_a_layout_row_names_exist():
    for folder, job in _layout_rows().items():
        for name in re.findall(r"`([\w/]+\.py)`", job):
            found = list((ROOT / folder).glob(f"**/{name}"))
            assert found, f"{folder}{name} named in docs/layout.md"


def test_the_top_of_the_package_holds_packages():
    loose = {p.name for p in (ROOT / "mpbench").glob("*.py")}
    assert loose == TOP_MODULES
