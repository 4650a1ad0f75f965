"""ONNX Runtime on static graphs (`--onnx-shapes static`): one graph per input shape.

For a module whose export with dynamic axes fails (a per-scene Python loop, a shape read as a
Python int), every axis is fixed at the inputs traced (`onnx.export_onnx(shapes="static")`), so
a graph serves one input shape only. `StaticOrtEngine` keeps a graph per shape: those of the
agent counts the suite times are made when it is prepared (in `prepare_s`); a graph for any
other shape (the throughput batch; the agent count of a chunk of the scored split, whose scenes
`engine(*inputs)` runs one at a time) is made when that shape is first bound or called, which
the suites never time (`bind` comes before the timed calls), its seconds in
`details["later_prepare_s"]`. Each graph is checked against torch eager on its own shape
(`onnx.parity_point`), an exact runtime's refused beyond PARITY_TOLERANCE as the dynamic
export is; `details["graphs"]` lists every graph: its shape, export and parity.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mpbench.core.errors import MpbenchError
from mpbench.profile.runtimes.engine import OrtEngine, parity_details, require_parity
from mpbench.profile.settings import PARITY_TOLERANCE, STATIC

if TYPE_CHECKING:
    from torch import Tensor

    from mpbench.profile.onnx import OrtSession

#: Seed of the random inputs each graph's parity check adds to its own.
PARITY_SEED = 0
#: A note the details and tables carry (`report.cost_tables`).
STATIC_NOTE = "ONNX: static shapes, one graph per agent count"


def shape_key(inputs: tuple) -> str:
    """'1x16x20x6 1x16': the shapes of a call's inputs, the key of its graph."""
    return " ".join("x".join(map(str, x.shape)) for x in inputs)


@dataclass
class Graph:
    """One static graph: its sessions per thread count and the one without memory arena."""

    sessions: dict[int, OrtSession]
    memory: OrtSession


#: `make(inputs, stem) -> (ONNX file, details)`: export (and quantise) a graph of those shapes.
GraphMaker = Callable[[tuple, str], tuple[Path, dict]]


class StaticOrtEngine(OrtEngine):
    """ONNX Runtime sessions of a static graph per input shape (module docstring)."""

    def __init__(self, runtime: str, exact: bool, model, make: GraphMaker, threads, **kw):
        super().__init__(runtime, exact, {}, None, **kw)
        self.model, self.make, self.threads = model, make, tuple(threads)
        self.graphs: dict[str, Graph] = {}
        self.prepared = False  #: set once the graphs of the suite's agent counts are made
        self.details.update(onnx_shapes=STATIC, note=STATIC_NOTE, graphs={})

    def graph(self, inputs: tuple) -> Graph:
        """The graph of `inputs`' shapes, made (exported, checked) if this is its first call."""
        from mpbench.profile.onnx import ParityResult, parity_point, sessions_of

        key = shape_key(inputs)
        if key in self.graphs:
            return self.graphs[key]
        start = time.perf_counter()
        path, made = self.make(inputs, f"-{len(self.graphs)}")
        sessions, memory = sessions_of(path, self.threads)
        graph = self.graphs[key] = Graph(sessions, memory)
        point = parity_point(self.model, self._run(graph), inputs, PARITY_SEED)
        self.details["graphs"][key] = {**made, "parity": asdict(point)}
        if self.exact and self.prepared:  # the suite's own graphs are checked together
            require_parity(self.runtime, ParityResult(self.runtime, (point,)), PARITY_TOLERANCE)
        if self.prepared:
            seconds = time.perf_counter() - start
            self.details["later_prepare_s"] = self.details.get("later_prepare_s", 0.0) + seconds
        return graph

    @staticmethod
    def _run(graph: Graph) -> Callable:
        return graph.sessions[max(graph.sessions)]

    def bind(self, inputs: tuple, threads: int) -> Callable[[], object]:
        sessions = self.graph(inputs).sessions
        if threads not in sessions:
            have = ", ".join(map(str, sessions))
            raise MpbenchError(f"{self.runtime}: no session of {threads} threads (have {have})")
        return sessions[threads].bind(inputs)

    def __call__(self, *inputs: Tensor) -> tuple[Tensor, Tensor]:
        """The outputs on a batch of scenes, run scene by scene (batch 1): a graph per agent
        count met, not per batch shape (a per-scene loop exported at a chunk of 256 scenes
        would unroll 256 times)."""
        import numpy as np
        import torch

        scenes = [tuple(x[b : b + 1] for x in inputs) for b in range(len(inputs[0]))]
        outs = [self._run(self.graph(one))(one) for one in scenes]
        traj, logits = (np.concatenate([o[i] for o in outs]) for i in (0, 1))
        return torch.from_numpy(traj), torch.from_numpy(logits)

    def memory(self, inputs: tuple) -> Callable[[], object] | None:
        return self.graph(inputs).memory.bind(inputs)

    def parity(self):
        """Every graph's parity with torch eager so far, as one `ParityResult`."""
        from mpbench.profile.onnx import ParityPoint, ParityResult

        points = [ParityPoint(**g["parity"]) for g in self.details["graphs"].values()]
        return ParityResult(getattr(self.model, "name", type(self.model).__name__), tuple(points))


def static_engine(
    runtime: str, exact: bool, model, make: GraphMaker, threads, agents: tuple[int, ...]
) -> StaticOrtEngine:
    """A StaticOrtEngine with the graphs of `agents` made (their seconds: `prepare_s`) and its
    parity over them in `details` ("parity" for an exact runtime, refused beyond
    PARITY_TOLERANCE, "vs_eager" for the others)."""
    start = time.perf_counter()
    engine = StaticOrtEngine(runtime, exact, model, make, threads)
    for n in agents:
        engine.graph(model.example_inputs(n))
    engine.prepared = True
    engine.prepare_s = time.perf_counter() - start
    if agents:
        result = engine.parity()
        engine.details["parity" if exact else "vs_eager"] = parity_details(result)
        if exact:
            require_parity(runtime, result, PARITY_TOLERANCE)
    return engine
