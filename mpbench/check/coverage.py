"""The counting check: every registered MAC counter on one scene of the table's agent count,
each with its coverage (`mpbench.profile.counting`). Below 100 % for the counter the efficiency
table uses (`REFERENCE_COUNTER`), or a share unknown, is a warning naming the uncounted ops: the
table's MACs then miss them."""

from __future__ import annotations

from mpbench.check.items import PASS, SKIP, WARN, Checklist
from mpbench.check.subject import Subject
from mpbench.core.errors import MpbenchError
from mpbench.profile.settings import REFERENCE_COUNTER

#: Uncounted ops named in the warning, at most.
SHOWN_OPS = 4


def _coverages(s: Subject) -> tuple[dict, object | None]:
    """({counter: coverage text}, the reference counter's MacCount or None)."""
    from mpbench.profile.counting import COUNTERS, count_macs

    shown, ref = {}, None
    for counter in COUNTERS:
        try:
            c = count_macs(s.model, s.settings.coverage_agents, counter)
        except MpbenchError:  # no analytic form of a user's model, say
            continue
        except Exception as e:
            shown[counter] = f"failed ({type(e).__name__})"
            continue
        shown[counter] = "?" if c.coverage is None else f"{100 * c.coverage:.1f} %"
        if counter == REFERENCE_COUNTER:
            ref = c
    return shown, ref


def check_coverage(s: Subject, out: Checklist) -> None:
    """Item "counter coverage"."""
    if not s.torch:
        out.add("counter coverage", SKIP, "not a torch model: its MACs are not counted")
        return
    shown, ref = _coverages(s)
    each = ", ".join(f"{k} {v}" for k, v in shown.items())
    n = s.settings.coverage_agents
    if ref is None:
        line = (
            f"{REFERENCE_COUNTER}, the table's counter, could not count it at {n} agents ({each})"
        )
        out.add("counter coverage", WARN, line)
        return
    if ref.coverage is not None and ref.coverage >= 1.0:
        line = f"{REFERENCE_COUNTER} (the table's) {ref.macs:,} MACs at {n} agents; {each}"
        out.add("counter coverage", PASS, line)
        return
    ops = sorted(ref.unsupported.items(), key=lambda kv: -kv[1])[:SHOWN_OPS]
    named = ", ".join(f"{op} x{calls}" for op, calls in ops)
    fix = (
        "register a rule for them (mpbench.profile.counting.register_rule) or build the module "
        "from counted ops"
    )
    line = (
        f"{REFERENCE_COUNTER} (the table's) misses ops at {n} agents: {named}; coverage {each}; "
        f"to fix: {fix}"
    )
    out.add("counter coverage", WARN, line)
