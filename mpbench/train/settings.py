"""Training settings: every default of `mpbench train` in one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass, fields

from mpbench.core.errors import MpbenchError

#: The val metrics an epoch may be selected on (`TrainSettings.select_metric`).
SELECT_METRICS = ("minFDE", "brier-minFDE")


@dataclass(frozen=True)
class TrainSettings:
    """The paper's recipe (Implementation Details) unless noted.

    Loss weights: alpha * NLL + beta * ADE + gamma * FDE (alpha 0.75, beta 1, gamma 0.5), plus
    ours: delta * the cross-entropy of the mode probabilities against the mode of least FDE
    (`mpbench.train.loss`; 0 gives the paper's loss). rank_temperature: that cross-entropy's
    target, the one mode of least FDE (0) or every mode weighted by softmax(-FDE / T), T metres
    (a soft target: modes nearly as good as the best are not pushed down as wrong).
    select_metric: what on val selects the epoch, steps the plateaus and counts the patience:
    "minFDE" at the model's K (FDE for one mode), or "brier-minFDE" (minFDE + (1 - p)^2, p the
    probability of that mode), which looks at the ranking too (`SELECT_METRICS`).
    Optimiser: Adam, lr 1e-3, default betas, batch 64 (the *global* batch: under torchrun each
    of W processes takes batch / W scenes of it). The paper decays the rate by 0.5 on plateaus;
    patience (epochs without improvement of the validation metric) is not given there: 3 here.
    Training stops early after `patience` epochs in which neither the raw nor the *smoothed*
    validation metric improved (None: never; `mpbench.train.stopping`: an exponential moving
    average with weight `stop_smoothing` on the past, 0 for the raw values alone), and at
    `epochs` at the latest: the cap
    is a bound, not the recipe (the paper does not say how long it trains). The epoch kept is
    the one of least raw validation metric.

    Augmentations, each drawn per scene and per epoch (`mpbench.train.augment`):
    p_rotate: the scene is rotated by k * 90 degrees, k uniform in {1, 2, 3} (inputs, goal
    points and target alike); p_drop / drop_rate: in a scene chosen with p_drop, each observed
    point of a non-focal agent is dropped with drop_rate; p_noise / noise_m: in a scene chosen
    with p_noise, observed positions get N(0, noise_m) metres per coordinate. The paper gives the
    augmentations and the 0.2 m, not how often they apply: the probabilities are ours. p_mirror
    (ours, not the paper's; 0 by default): the scene is mirrored across the focal agent's
    heading, y -> -y (inputs, goal points and target alike), before any turn.

    train_only: parameter-name prefixes (a module's dotted path, e.g. "score_head") that train;
    every other parameter is frozen (`mpbench.train.init`; empty: all train). It needs a
    starting checkpoint (`mpbench train --init`): frozen random weights are never the recipe.

    max_scenes / max_val_scenes: use only the first N scenes of train / val (quick runs, tests).
    num_threads: torch intra-op threads per process (None: torch's default).
    micro_batches: each process's share of a global batch is run in this many pieces, their
    gradients accumulated before the step: a batch's gradient with less memory. The train split
    is cut into W * micro_batches blocks, one per piece (`mpbench.train.data.Shards`), so one
    process with micro_batches = W does exactly the arithmetic of W processes (bit for bit, W a
    power of 2), and another micro_batches draws other batches.
    """

    epochs: int = 100
    patience: int | None = 8
    stop_smoothing: float = 0.5
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    alpha: float = 0.75
    beta: float = 1.0
    gamma: float = 0.5
    delta: float = 1.0
    rank_temperature: float = 0.0
    select_metric: str = "minFDE"
    plateau_factor: float = 0.5
    plateau_patience: int = 3
    augment: bool = True
    p_rotate: float = 0.5
    p_mirror: float = 0.0
    p_drop: float = 0.5
    drop_rate: float = 0.1
    p_noise: float = 0.5
    noise_m: float = 0.2
    seed: int = 0
    train_only: tuple[str, ...] = ()
    max_scenes: int | None = None
    max_val_scenes: int | None = None
    num_threads: int | None = None
    micro_batches: int = 1

    def __post_init__(self) -> None:
        positive = ("epochs", "batch", "lr")
        for name in positive:
            if not getattr(self, name) > 0:
                raise MpbenchError(
                    f"training setting {name} must be positive, got {getattr(self, name)!r}"
                )
        for name in ("p_rotate", "p_mirror", "p_drop", "drop_rate", "p_noise"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise MpbenchError(f"training setting {name} must be in [0, 1]")
        for name in (
            "weight_decay",
            "alpha",
            "beta",
            "gamma",
            "delta",
            "rank_temperature",
            "noise_m",
            "plateau_patience",
        ):
            if getattr(self, name) < 0:
                raise MpbenchError(f"training setting {name} must not be negative")
        if self.select_metric not in SELECT_METRICS:
            raise MpbenchError(
                f"training setting select_metric must be one of {', '.join(SELECT_METRICS)}, "
                f"got {self.select_metric!r}"
            )
        if not 0.0 <= self.stop_smoothing < 1.0:
            raise MpbenchError("training setting stop_smoothing must be in [0, 1)")
        if not 0.0 < self.plateau_factor < 1.0:
            raise MpbenchError("training setting plateau_factor must be in (0, 1)")
        if not all(isinstance(p, str) and p for p in self.train_only):
            raise MpbenchError("training setting train_only must be parameter-name prefixes")
        object.__setattr__(self, "train_only", tuple(self.train_only))  # a list from JSON
        for name in ("max_scenes", "max_val_scenes", "num_threads", "micro_batches", "patience"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise MpbenchError(f"training setting {name} must be at least 1, got {value}")

    @classmethod
    def from_dict(cls, d: dict) -> TrainSettings:
        """Settings from `asdict(settings)` (a checkpoint's), ignoring unknown keys."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})
