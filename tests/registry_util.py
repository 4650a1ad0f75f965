"""Throwaway registry entries for tests."""

from __future__ import annotations

import contextlib

from mpbench import registry


@contextlib.contextmanager
def temp_model(name: str, factory, modes: int = 1, **kw):
    """Register a model for the duration of a test (family "user", input "Traj.")."""
    registry.list_models()  # the built-ins first
    registry.register_model(name, family="user", input_kind="Traj.", modes=modes, **kw)(factory)
    try:
        yield name
    finally:
        registry._MODELS.pop(name, None)
