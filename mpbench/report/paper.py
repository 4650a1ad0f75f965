"""Figures published by the paper: Table 1 (accuracy) and Table 2 (efficiency) of
mapfe4mp-cvprw2022.tex, copied as printed.

These are *reported* numbers, not measured by mpbench. Tables show them only in a block of their
own, labelled REPORTED_LABEL, never bolded against measured rows nor mixed in with them. The paper
does not say per row which split a number is on: its Table 1 caption reads "Results on the
Argoverse Benchmark" and borrows rows from the Argoverse, HOME and GOHOME papers (leaderboard,
test), while its own models were "validated on the official Argoverse validation set".
"""

from __future__ import annotations

from dataclasses import dataclass, field

CITATION = (
    "Gómez-Huélamo, Conde, Ortiz: Exploring Map-based Features for Efficient Attention-based "
    "Vehicle Motion Prediction, CVPR 2022 Workshops, Table 1"
)
REPORTED_LABEL = "reported (paper, Argoverse 1 val/test as the paper states)"


@dataclass(frozen=True)
class ReportedRow:
    """One row of the paper's Table 1. Values in metres, None where the paper leaves the cell
    empty; `spread` holds the ± the paper prints (the state-of-the-art rows)."""

    model: str
    input_kind: str | None  #: None where the paper leaves the Input cell empty
    ade: float | None  #: K=1
    fde: float | None  #: K=1
    min_ade: float | None  #: K=6
    min_fde: float | None  #: K=6
    spread: dict[str, float] = field(default_factory=dict)  #: key ("ade", ...) -> ±

    def values(self) -> dict[str, float | None]:
        return {"ade": self.ade, "fde": self.fde, "min_ade": self.min_ade, "min_fde": self.min_fde}


_M = "Map + Traj."
REPORTED_ROWS: tuple[ReportedRow, ...] = (
    ReportedRow("Constant Velocity", None, 3.53, 7.89, None, None),
    ReportedRow("Argoverse Baseline (NN)", None, 3.45, 7.88, 1.71, 3.29),
    ReportedRow("SGAN", _M, 3.61, 5.39, None, None),
    ReportedRow("TPNet", _M, 2.33, 5.29, None, None),
    ReportedRow("Challenge Winner: uulm-mrm (2nd)", _M, 1.90, 4.19, 0.94, 1.55),
    ReportedRow("Challenge Winner: Jean (1st)", _M, 1.74, 4.24, 0.98, 1.42),
    ReportedRow("TNT", _M, 1.77, 3.91, 0.94, 1.54),
    ReportedRow("mmTransformer", _M, 1.77, 4.00, 0.84, 1.33),
    ReportedRow("HOME", _M, 1.72, 3.73, 0.92, 1.36),
    ReportedRow("LaneConv", _M, 1.71, 3.78, 0.87, 1.36),
    ReportedRow("UberATG", _M, 1.70, 3.77, 0.87, 1.36),
    ReportedRow("LaneRCNN", _M, 1.70, 3.70, 0.90, 1.45),
    ReportedRow("GOHOME", _M, 1.69, 3.65, 0.94, 1.45),
    ReportedRow("TPCN", _M, 1.58, 3.49, 0.82, 1.24),
    ReportedRow(
        "State-of-the-art (top-10)",
        _M,
        1.57,
        3.44,
        0.79,
        1.17,
        {"ade": 0.06, "fde": 0.15, "min_ade": 0.02, "min_fde": 0.04},
    ),
    ReportedRow(
        "State-of-the-art (top-25)",
        _M,
        1.63,
        3.59,
        0.81,
        1.22,
        {"ade": 0.08, "fde": 0.20, "min_ade": 0.03, "min_fde": 0.06},
    ),
    ReportedRow("Ours LSTM (Unimodal)", "Traj.", 1.80, 4.02, None, None),
    ReportedRow("Ours Transformer", "Traj.", 1.77, 3.90, 0.94, 1.45),
    ReportedRow("Ours LSTM + Map Features (Goals)", "Map* + Traj.", 1.76, 3.91, None, None),
    ReportedRow("Ours Transformer + Map Features (Goals)", "Map* + Traj.", 1.74, 3.84, 0.92, 1.40),
)


@dataclass(frozen=True)
class ReportedCost:
    """One row of the paper's Table 2: parameters (millions), ADE (m), FLOPs (G) as printed
    (the paper takes GFLOPs = 2 x fvcore's GMACs)."""

    model: str
    params_m: float
    ade: float
    gflops: float


EFFICIENCY_CITATION = CITATION.replace("Table 1", "Table 2")
REPORTED_EFFICIENCY: tuple[ReportedCost, ...] = (
    ReportedCost("HOME", 5.1, 1.72, 4.80),
    ReportedCost("GOHOME", 0.40, 1.69, 0.09),
    ReportedCost("CtsConv", 1.08, 1.85, 4.32),
    ReportedCost("R18-k3-c1-r100", 0.25, 2.21, 0.66),
    ReportedCost("R18-k3-c1-r400", 0.25, 2.16, 10.56),
    ReportedCost("VectorNet", 0.07, 1.81, 0.041),
    ReportedCost("Ours", 0.1, 1.74, 0.018),
)
