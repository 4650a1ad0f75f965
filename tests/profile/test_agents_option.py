"""`--agents 1,8,64`: one parser with one-line errors, the cost suites measure the counts asked
(with the efficiency table's column), and a run resumed with other counts measures the counts
a model lacks rather than reusing the folder as it is."""

from __future__ import annotations

import argparse
from collections import Counter

import pytest

from mpbench.cli.options import agents_of
from mpbench.core.errors import MpbenchError
from mpbench.data.bulk import LoadOptions
from mpbench.profile.settings import AGENT_COUNTS, CostSettings
from mpbench.run.records import RunFile
from mpbench.run.suites import run_suites
from tests.profile.runtimes.tiny import TinyModel
from tests.registry_util import temp_model


def _agents(text):
    return agents_of(argparse.Namespace(agents=text))


def test_parser():
    assert _agents(None) is None
    assert _agents("64,1, 8,8") == (1, 8, 64)
    for bad, why in (("1,x", "'x' is not an agent count"), ("1,,2", "'' is not"),
                     ("-3", "'-3' is not"), ("0,4", "must be at least 1")):  # fmt: skip
        with pytest.raises(MpbenchError, match=f"^--agents {bad}: .*{why}") as e:
            _agents(bad)
        assert "\n" not in str(e.value)


def test_settings_measure_the_counts_asked_and_keep_the_identity():
    asked = CostSettings.of(agents=(64, 1, 8))
    assert asked.sweep() == asked.latency_sweep() == (1, 8, 10, 64)
    assert asked.raw_sweep() == (1, 10, 64)  # the raw counters' counts among those asked
    assert asked.identity() == CostSettings.of().identity()  # a resumed run may ask for others
    assert asked.asked() == {"agents": [1, 8, 64]} and CostSettings.of().asked() == {}
    assert CostSettings.of().sweep() == tuple(sorted({*AGENT_COUNTS, 10}))
    quick = CostSettings.of(quick=True, agents=(2,), onnx_shapes="static")
    assert quick.sweep() == (2, 10) and quick.asked()["onnx_shapes"] == "static"


def _run(out, agents):
    cost = CostSettings.of(quick=True, runtimes=("torch-eager",), agents=agents)
    cost = CostSettings(**{**cost.__dict__, "table_agents": 2})
    opts = LoadOptions(cache_dir=out / "cache", progress=False)
    run_suites(["tiny"], ("complexity", "latency"), data="synthetic:scenes=20", out=out,
               load_options=opts, cost=cost)  # fmt: skip
    return RunFile.load(out)


def test_resumed_run_measures_the_counts_it_lacks(tmp_path):
    with temp_model("tiny", TinyModel, modes=2):
        first = _run(tmp_path, (1,))
        again = _run(tmp_path, (1, 3))
    fv = Counter(r.n_agents for r in again.records if r.metric == "macs" and r.counter == "fvcore")
    assert fv == {1: 1, 2: 1, 3: 1}  # 3 counted; 1 and 2 stand, not counted twice
    lat = [r for r in again.records if r.metric == "latency_p50_ms" and r.batch == 1]
    assert {r.n_agents for r in lat} == {1, 2, 3}
    assert {r.session for r in lat} == {1}  # timed again whole, in the second session
    assert Counter((r.runtime, r.threads, r.n_agents) for r in lat).most_common(1)[0][1] == 1
    assert again.sessions[1]["cost"] == {"agents": [1, 3]}
    assert {r.n_agents for r in first.records if r.metric == "latency_p50_ms"} == {1, 2}


def test_cli_refuses_bad_agents_in_one_line_before_any_work(capsys, tmp_path):
    from tests.cli.common import assert_one_line_error, run

    out = tmp_path / "out"
    code, _, err = run(capsys, "run", "--model", "constant_velocity", "--agents", "4,0",
                       "--out", str(out))  # fmt: skip
    assert code == 2 and not (out / "run.json").exists()
    assert_one_line_error(err, "--agents 4,0", "at least 1")
