"""Accuracy rows `MODEL@RUNTIME` of the non-exact runtimes: scored through the runtime with the
model's own encoding, named and described as variants, resumable, and absent where the runtime
does not apply."""

from __future__ import annotations

import pytest

from mpbench.cli import main
from mpbench.data.bulk import LoadOptions
from mpbench.run.runtime_accuracy import scored_runtimes, variant_name
from mpbench.run.suites import run_suites
from tests.profile.runtimes.tiny import IgnoresModule, NoLinear, TinyModel, UnusedLinear
from tests.registry_util import temp_model

DATA = "synthetic:scenes=40,seed=4"
INT8 = ("onnxruntime-int8", "torch-int8")
RUNTIMES = (*INT8, "torch-eager")  #: part of the run's cost identity, so the same on resuming


@pytest.fixture(scope="module")
def models():
    with temp_model("tiny", TinyModel, modes=2), temp_model("no_linear", NoLinear):
        yield ["tiny", "no_linear", "constant_velocity"]


@pytest.fixture(scope="module")
def run(models, tmp_path_factory):
    out = tmp_path_factory.mktemp("acc")
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    return run_suites(
        models, ("accuracy",), data=DATA, out=out, load_options=opts, runtimes=RUNTIMES
    )


def _values(run, model) -> dict:
    return {(r.metric, r.k): r.value for r in run.records if r.model == model}


def test_only_non_exact_cpu_runtimes_are_scored():
    assert scored_runtimes() == list(INT8)
    assert scored_runtimes(["torch-eager", "torch-compile", "onnxruntime"]) == []
    assert variant_name("tiny", "torch-int8") == "tiny@torch-int8"


def test_variant_rows_exist_and_differ_from_the_model(run):
    base = _values(run, "tiny")
    for runtime in INT8:
        name = variant_name("tiny", runtime)
        got = _values(run, name)
        assert set(got) == set(base)
        assert got[("FDE", 1)] != base[("FDE", 1)]
        assert abs(got[("FDE", 1)] - base[("FDE", 1)]) < 0.5 * base[("FDE", 1)]
        meta = run.models[name]
        assert meta["base_model"] == "tiny" and meta["runtime"] == runtime
        assert meta["exact"] is False and meta["modes"] == 2
        assert meta.get("onnx_shapes") == ("dynamic" if runtime == "onnxruntime-int8" else None)
        assert run.details["runtime-accuracy"][name]["prepare_s"] > 0
    assert not any(r.model == "tiny@torch-eager" for r in run.records)


def test_no_variant_where_the_runtime_does_not_apply(run):
    names = {r.model for r in run.records}
    assert "no_linear" in names and not any(n.startswith("no_linear@") for n in names)
    assert not any(n.startswith("constant_velocity@") for n in names)
    assert not run.errors


def test_variants_resume(run, models, capsys):
    before = len(run.records)
    again = run_suites(
        models, ("accuracy",), data=DATA, out=run.path.parent, runtimes=RUNTIMES,
        load_options=LoadOptions(cache_dir=run.path.parent / "cache", progress=False),
    )  # fmt: skip
    assert len(again.records) == before
    assert "tiny@torch-int8: already in" in capsys.readouterr().err


def test_unknown_runtime_on_the_command_line(tmp_path, capsys):
    code = main(["run", "--model", "constant_velocity", "--runtime", "tensorrt", "--out",
                 str(tmp_path)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "unknown runtime 'tensorrt'" in err and err.count("\n") == 1


@pytest.fixture(scope="module")
def refused(tmp_path_factory):
    """A run of models whose int8 rows would be the fp32 model's: one whose `predict` never
    calls `self.module`, one whose only quantised layer its forward never uses."""
    out = tmp_path_factory.mktemp("refused")
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    with (
        temp_model("ignores_module", IgnoresModule, modes=2),
        temp_model("unused_linear", UnusedLinear),
    ):
        yield run_suites(
            ["ignores_module", "unused_linear"], ("accuracy",), data="synthetic:scenes=20,seed=4",
            out=out, load_options=opts, runtimes=RUNTIMES,
        )  # fmt: skip


def test_a_variant_whose_module_is_never_called_is_an_error(refused):
    errors = {e.model: e.message for e in refused.errors}
    for runtime in INT8:
        name = variant_name("ignores_module", runtime)
        assert errors[name] == (
            f"{runtime} not scored: predict never called the module swapped for {runtime} "
            "(the rows would be the fp32 model's)"
        )
        assert not any(r.model == name for r in refused.records)
    assert any(r.model == "ignores_module" for r in refused.records)  # its own rows stand


def test_a_variant_bit_identical_to_eager_is_an_error(refused):
    name = variant_name("unused_linear", "torch-int8")
    errors = {e.model: e.message for e in refused.errors}
    assert errors[name].startswith("torch-int8 not scored: its outputs are bit-identical")
    assert "\n" not in errors[name]
    assert not any(r.model == name for r in refused.records)
    assert variant_name("unused_linear", "onnxruntime-int8") not in errors  # does not apply
