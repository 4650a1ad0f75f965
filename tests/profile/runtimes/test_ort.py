"""The ONNX Runtime runtimes' files: int8 preparation writes only into its work folder."""

from __future__ import annotations

from pathlib import Path

import torch

from mpbench.profile.runtimes import prepare_runtime
from tests.registry_util import create_for_test


def test_int8_preparation_leaves_the_current_folder_alone(tmp_path, monkeypatch):
    """VectorNet's graph stops ONNX Runtime's symbolic shape inference short, which then saves
    `sym_shape_infer_temp.onnx` and a `<uuid>.data` to the current folder: they land in the
    runtime's work folder (given relative to the current folder, as a user may)."""
    torch.manual_seed(0)
    monkeypatch.chdir(tmp_path)
    engine = prepare_runtime("onnxruntime-int8", create_for_test("vectornet"), Path("w"))
    quant = engine.details["quantisation"]
    assert quant["pre_process"] is False  # the case that writes the files
    assert "Incomplete symbolic shape inference" in quant["pre_process_error"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w"]
    assert (tmp_path / "w" / "sym_shape_infer_temp.onnx").is_file()
    assert quant["quantised_nodes"] > 0
