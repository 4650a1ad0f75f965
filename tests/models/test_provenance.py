"""Where a model's code came from, in its run record: mpbench's version and git revision for a
built-in model, a plug-in's distribution and version, a digest of a loose module's source."""

from __future__ import annotations

import sys

import pytest

import mpbench.models.registry as registry
from mpbench import __version__
from mpbench.data.bulk import LoadOptions
from mpbench.models.provenance import code_provenance, source_digest
from mpbench.models.registry import model_provenance
from mpbench.run.records import RunFile
from mpbench.run.suites import run_suites

PLUGIN = """
from baselines.constant_velocity import ConstantVelocity
from mpbench.models.registry import register_model


@register_model(family="user", input_kind="Traj.", modes=1)
def {name}():
    return ConstantVelocity()
"""


@pytest.fixture
def scratch(monkeypatch, tmp_path):
    """A registry copy to register into, and `tmp_path` on sys.path; restored afterwards."""
    registry.list_models()
    monkeypatch.setattr(registry, "_MODELS", dict(registry._MODELS))
    monkeypatch.syspath_prepend(str(tmp_path))
    code_provenance.cache_clear()
    yield tmp_path
    code_provenance.cache_clear()


def _module(folder, module: str, model: str) -> None:
    (folder / f"{module}.py").write_text(PLUGIN.format(name=model))
    sys.modules.pop(module, None)
    registry.import_models([module])


def test_builtin_model_carries_mpbench_version_and_revision():
    p = model_provenance("constant_velocity")
    assert p["distribution"] == "mpbench" and p["version"] == __version__
    assert p["module"] == "baselines.constant_velocity" and "git_sha" in p
    assert "source_sha256" not in p


def test_installed_plugin_version_in_run_json(scratch):
    info = scratch / "plugdemo_h4-2.5.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: plugdemo-h4\nVersion: 2.5.1\n")
    (info / "top_level.txt").write_text("plugdemo_h4\n")
    _module(scratch, "plugdemo_h4", "plug_model_h4")
    opts = LoadOptions(cache_dir=scratch / "cache", progress=False)
    out = scratch / "run"
    run_suites(["plug_model_h4"], ("complexity",), data="synthetic:scenes=20", out=out,
               load_options=opts)  # fmt: skip
    meta = RunFile.load(out).models["plug_model_h4"]
    assert meta["provenance"] == {
        "module": "plugdemo_h4",
        "distribution": "plugdemo-h4",
        "version": "2.5.1",
    }


def test_loose_module_carries_a_digest_of_its_source(scratch):
    _module(scratch, "loose_h4", "loose_model_h4")
    p = model_provenance("loose_model_h4")
    assert "distribution" not in p and p["source_files"] == 1
    assert p["source_sha256"] == source_digest("loose_h4")[0]
    (scratch / "loose_h4.py").write_text(PLUGIN.format(name="loose_model_h4") + "# edited\n")
    assert source_digest("loose_h4")[0] != p["source_sha256"]
    pkg = scratch / "loose_pkg_h4"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "more.py").write_text("X = 1\n")
    digest, files = source_digest("loose_pkg_h4")
    assert files == 2 and len(digest) == 64
    (pkg / "more.py").write_text("X = 2\n")  # a sibling of the factory's module counts too
    assert source_digest("loose_pkg_h4")[0] != digest


def test_a_run_refuses_to_resume_a_plugin_whose_code_changed(scratch):
    """Records of a plug-in's old code are not mixed with its new code's: resuming after an
    edit is a one-line refusal (--redo measures it again); unchanged, it resumes."""
    from mpbench.core.errors import MpbenchError

    _module(scratch, "edited_h4", "edited_model_h4")
    opts = LoadOptions(cache_dir=scratch / "cache", progress=False)
    kw = dict(data="synthetic:scenes=20", out=scratch / "run", load_options=opts)
    run_suites(["edited_model_h4"], ("accuracy",), **kw)
    run_suites(["edited_model_h4"], ("accuracy",), **kw)  # the same code: resumes
    (scratch / "edited_h4.py").write_text(PLUGIN.format(name="edited_model_h4") + "# edited\n")
    code_provenance.cache_clear()
    with pytest.raises(MpbenchError) as e:
        run_suites(["edited_model_h4"], ("accuracy",), **kw)
    msg = str(e.value)
    assert "\n" not in msg and "edited_model_h4's code changed" in msg and "source_sha256" in msg
    assert "--redo edited_model_h4" in msg
    run = run_suites(["edited_model_h4"], ("accuracy",), redo=["edited_model_h4"], **kw)
    assert run.done("edited_model_h4")
    run_suites(["edited_model_h4"], ("accuracy",), **kw)  # redone: the new code resumes
