"""When training stops early: patience counted on an exponentially smoothed val value.

The epoch *kept* is the one of least raw val value (`Trainer.keep_if_best`): that choice is
made on the val split, as the model's own. The decision to *stop* is different: counted on the
raw value, one lucky epoch starts the patience early and a noisy stretch after it ends training
while the model still improves (AV2 `lstm_mhsa` and `lstm_mhsa_goals` seed 2 stopped at 30 and 39
epochs where seeds 0 and 1 ran 50 to 58, each the worst of its three). Smoothing the values
first, s_1 = v_1 and s_t = a s_{t-1} + (1 - a) v_t (weight a = `TrainSettings.stop_smoothing`;
0: the raw values), stops training only when the trend has not improved for `patience` epochs.
A smoothed value alone can also end a run too early: one spike holds the average up for epochs
while the raw value still improves (synthetic `lstm_mhsa_goals` seed 1 stopped 3 epochs after a
new raw best, its average held above its minimum by two spikes; 12 of the 84 smoothed early
stops among one machine's checkpoint sidecars ended within `patience` of the epoch they kept).
So the count runs from the later of the two bests: training stops when neither the raw nor the
smoothed value has improved for `patience` epochs, never within `patience` epochs of the epoch
it keeps, and never before the trend has stalled. With weight 0 the two are the raw rule.
"""

from __future__ import annotations

from collections.abc import Sequence


def smoothed(values: Sequence[float], weight: float) -> list[float]:
    """The exponential moving average of `values` (one per epoch) with `weight` on the past."""
    out: list[float] = []
    for v in values:
        out.append(v if not out else weight * out[-1] + (1.0 - weight) * v)
    return out


def _since_least(values: Sequence[float]) -> int:
    """Epochs since the least of `values` (0: the last is; the first of equal values counts)."""
    return len(values) - 1 - min(range(len(values)), key=values.__getitem__)


def epochs_since_best(values: Sequence[float], weight: float) -> int:
    """Epochs since the later of the least raw and the least smoothed value (0: the last
    epoch's is either)."""
    return min(_since_least(values), _since_least(smoothed(values, weight)))
