"""The intersections of a synthetic world, the steps of `build_world` after the roads.

`connect`: at every intersection, connector lanes (cubic curves) from each arriving lane to the
lanes it may take, tagged left / straight / right. `place_controls`: traffic signals at
intersections of three or more roads (all where two arterials cross, a share where an arterial
meets a local street), stop signs on the minor axis of the others, and each signal's cycle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mpbench.data.synthetic import libm
from mpbench.data.synthetic.roads import CONNECTOR, NONE, LaneList, Network, resample

if TYPE_CHECKING:
    from mpbench.data.synthetic.settings import WorldSettings

STRAIGHT, LEFT, RIGHT = 0, 1, 2  #: connector turn tags
TURN_NAMES = ("straight", "left", "right")
SIGNAL_FROM_DEGREE = 3  #: intersections of this many roads or more have signals or stop signs
THROUGH_DEGREE = 2  #: a node where a road only bends: every lane goes on, whatever its turn


def _hermite(p0, t0, p1, t1, pull: float, n: int) -> np.ndarray:
    """A cubic from p0 (unit tangent t0) to p1 (tangent t1), (n, 2), its end tangents `pull`
    times the chord long: a connector's centre line."""
    k = pull * np.hypot(*(p1 - p0))
    u = np.linspace(0.0, 1.0, n)[:, None]
    u3 = libm.power(u, 3)
    h00, h10 = 2 * u3 - 3 * u**2 + 1, u3 - 2 * u**2 + u
    h01, h11 = -2 * u3 + 3 * u**2, u3 - u**2
    return h00 * p0 + h10 * k * t0 + h01 * p1 + h11 * k * t1


def _angle(v: np.ndarray) -> float:
    return float(libm.arctan2(v[1], v[0]))


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _turn(t_in: np.ndarray, t_out: np.ndarray, s: WorldSettings) -> int:
    """The turn tag from direction `t_in` to `t_out`: straight within `straight_within_deg`."""
    dh = _wrap(_angle(t_out) - _angle(t_in))
    if abs(dh) < np.radians(s.straight_within_deg):
        return STRAIGHT
    return LEFT if dh > 0 else RIGHT


def _turn_options(
    lanes: LaneList, ins: list[int], outs: list[list[int]], degree, s: WorldSettings
) -> dict[int, list[tuple[int, int]]]:
    """Per arriving lane of `ins` (one road's, inner to outer): the (leaving lane, turn) pairs
    it may take into the roads `outs` (each its leaving lanes, inner to outer). Straight on (or
    through a bend): lane by lane; left: from the innermost lane; right: from the outermost."""
    t_in = np.diff(lanes.lines[ins[0]][-2:], axis=0)[0]
    options: dict[int, list[tuple[int, int]]] = {i: [] for i in ins}
    turns = []
    for ls in outs:
        tag = _turn(t_in, np.diff(lanes.lines[ls[0]][:2], axis=0)[0], s)
        turns.append((tag, ls))
        if tag == STRAIGHT or degree == THROUGH_DEGREE:
            pairs = [(i, ls[min(k, len(ls) - 1)]) for k, i in enumerate(ins)]
        elif tag == LEFT:
            pairs = [(ins[0], ls[0])]
        else:
            pairs = [(ins[-1], ls[-1])]
        for i, o in pairs:
            options[i].append((o, tag))
    for k, i in enumerate(ins):  # a middle lane with no straight on may turn either way
        if not options[i]:
            options[i] = [(ls[min(k, len(ls) - 1)], tag) for tag, ls in turns]
    return options


def _add_connector(lanes: LaneList, i: int, o: int, tag: int, s: WorldSettings) -> int:
    """A connector lane from the end of lane `i` to the start of lane `o`; its id."""
    p0, p1 = lanes.lines[i][-1], lanes.lines[o][0]
    t0 = np.diff(lanes.lines[i][-2:], axis=0)[0]
    t1 = np.diff(lanes.lines[o][:2], axis=0)[0]
    curve = _hermite(
        p0, t0 / np.hypot(*t0), p1, t1 / np.hypot(*t1), s.connector_pull, s.connector_points
    )
    return lanes.add(resample(curve, s.sample_m), CONNECTOR, lanes.limit[o], turn=tag)


def connect(
    lanes: LaneList,
    arriving: dict[tuple[int, int], list[int]],
    leaving: dict[tuple[int, int], list[int]],
    degree: np.ndarray,
    s: WorldSettings,
) -> list[list[int]]:
    """Add the connectors of every intersection to `lanes` (road lanes only so far); every
    lane's successors: a road lane's connectors, a connector's road lane. A connector takes the
    speed limit of the road it leads to."""
    succ: list[list[int]] = [[] for _ in range(len(lanes))]
    for (node, r_in), ins in arriving.items():
        outs = [ls for (nd, r), ls in leaving.items() if nd == node and r != r_in]
        for i, opts in _turn_options(lanes, ins, outs, degree[node], s).items():
            for o, tag in opts:
                succ[i].append(_add_connector(lanes, i, o, tag, s))
                succ.append([o])
    return succ


@dataclass(frozen=True, eq=False)
class Controls:
    """signal: (J,) bool; cycle_s: (J,) s, each signal's cycle; group: (L,) int8, a lane's
    signal phase group (its axis, 0 or 1; -1 where unsignalised); stop_sign: (L,) bool."""

    signal: np.ndarray
    cycle_s: np.ndarray
    group: np.ndarray
    stop_sign: np.ndarray


def _arterial_axes(net: Network) -> np.ndarray:
    """(J, 2) bool [node, axis]: an arterial crosses the node along the axis."""
    art = np.zeros((len(net.node_xy), 2), bool)
    for (a, b), ax, is_art in zip(net.roads, net.axis, net.arterial, strict=True):
        art[a, ax] |= is_art
        art[b, ax] |= is_art
    return art


def _approach_controls(
    lanes: LaneList, n_road_lanes: int, degree, signal, minor_axis
) -> tuple[np.ndarray, np.ndarray]:
    """(group, stop_sign) of every lane: a road lane ending at a signal takes its axis as
    its phase group; one ending on the minor axis of an unsignalised intersection, a stop sign."""
    stop_sign = np.zeros(len(lanes), bool)
    end = np.array(lanes.end_node)
    group = np.full(len(lanes), NONE, np.int8)
    for i in range(n_road_lanes):
        d = np.diff(lanes.lines[i][-2:], axis=0)[0]
        axis = 0 if abs(d[0]) >= abs(d[1]) else 1
        if signal[end[i]]:
            group[i] = axis
        elif degree[end[i]] >= SIGNAL_FROM_DEGREE:
            stop_sign[i] = axis == minor_axis[end[i]]
    return group, stop_sign


def place_controls(
    rng: np.random.Generator, net: Network, lanes: LaneList, n_road_lanes: int, s: WorldSettings
) -> Controls:
    """Signals (all arterial-arterial intersections, `signal_share` of arterial-local ones) and
    stop signs (on the local axis; between two locals, on a random axis) where three or more
    roads meet; the lanes' phase groups and stop signs; each node's cycle."""
    n_nodes = len(net.node_xy)
    art = _arterial_axes(net)
    mixed = art[:, 0] != art[:, 1]
    signal = (net.degree >= SIGNAL_FROM_DEGREE) & (
        art.all(1) | (mixed & (rng.random(n_nodes) < s.signal_share))
    )
    minor_axis = np.where(mixed, art[:, 0], rng.integers(0, 2, n_nodes))
    group, stop_sign = _approach_controls(lanes, n_road_lanes, net.degree, signal, minor_axis)
    cycle_s = rng.uniform(*s.cycle_s, n_nodes)
    return Controls(signal=signal, cycle_s=cycle_s, group=group, stop_sign=stop_sign)
