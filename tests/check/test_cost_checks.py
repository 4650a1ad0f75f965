"""The cost checks' verdicts: the table's counter missing an op is a warning naming it, dynamo's
graph breaks, frames left to eager and recompiles between agent counts are warnings (read from
its counters, `DynamoCounts`), a size-1 graph of its own is not."""

from __future__ import annotations

from mpbench.check import Checklist, Subject
from mpbench.check.compiled import _call_order, _warning
from mpbench.check.coverage import check_coverage
from mpbench.check.items import PASS, WARN
from mpbench.core.task import AV1
from mpbench.profile.runtimes.dynamo import DynamoCounts
from tests.check import models
from tests.profile.runtimes.tiny import TinyModel


def coverage_of(cls) -> Checklist:
    out = Checklist(cls.name, "av1")
    check_coverage(Subject(cls.name, cls(task=AV1), AV1, cls.modes, None, {}), out)
    return out


def test_an_op_the_tables_counter_misses_is_a_warning_naming_it():
    out = coverage_of(models.UncountedOp)
    assert [i.status for i in out.items] == [WARN] and out.ok
    line = out.items[0].text()
    assert "fvcore (the table's) misses ops at 10 agents: aten::cdist x1" in line
    assert "register_rule" in line


def test_full_coverage_passes():
    out = coverage_of(TinyModel)
    assert [i.status for i in out.items] == [PASS]
    assert "fvcore (the table's) 2,144 MACs at 10 agents" in out.items[0].line


def one_graph(**kw) -> DynamoCounts:
    return DynamoCounts(**{"frames": 1, "frames_ok": 1, "graphs": 1, **kw})


def test_a_graph_for_one_agent_is_no_recompile():
    order = _call_order((1, 7, 64))
    assert order == [7, 64, 1]
    assert _warning({7: one_graph(), 64: DynamoCounts(), 1: one_graph()}, order) is None


def test_breaks_fallbacks_and_recompiles_are_warned_of():
    order = [7, 64, 1]
    broken = one_graph(graphs=2, graph_breaks=1, reasons={"Attempted to wrap RNN": 1})
    line = _warning({7: broken, 64: one_graph(), 1: DynamoCounts()}, order)
    assert line.startswith("1 graph break(s), recompiled at 64 agents (a size was baked in")
    assert "(Attempted to wrap RNN)" in line and "to improve: " in line
    eager = DynamoCounts(frames=1, frames_ok=0)
    none = DynamoCounts()
    assert "1 frame(s) left to eager" in _warning({7: eager, 64: none, 1: none}, order)
