"""What the plug-in's tests share: one folder of parsed scenes for the whole session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    """mpbench's cache of generated scenes (`--cache-dir`), shared by every test here."""
    return tmp_path_factory.mktemp("mpbench-cache")
