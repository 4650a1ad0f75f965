import pytest

from mpbench.core.errors import MpbenchError
from mpbench.train.settings import TrainSettings
from mpbench.train.stopping import epochs_since_best, smoothed


def test_smoothing_is_an_exponential_moving_average_from_the_first_value():
    assert smoothed([4.0, 2.0, 2.0], 0.5) == [4.0, 3.0, 2.5]
    assert smoothed([4.0, 2.0, 3.0], 0.0) == [4.0, 2.0, 3.0]  # weight 0: the raw values
    assert smoothed([], 0.5) == []


def test_epochs_since_best_counts_from_the_least_smoothed_value():
    noisy = [5.0, 3.5, 4.5, 3.7, 4.0]
    assert epochs_since_best(noisy, 0.0) == 3  # raw: the lucky epoch 2 (index 1) is the best
    assert epochs_since_best(noisy, 0.5) == 0  # smoothed: 5, 4.25, 4.38, 4.04, 4.02
    assert epochs_since_best([3.0, 3.0, 3.0], 0.0) == 2  # the first of equal values counts


@pytest.mark.parametrize("weight", [-0.1, 1.0])
def test_a_smoothing_weight_outside_0_1_is_refused(weight):
    with pytest.raises(MpbenchError, match="stop_smoothing must be in"):
        TrainSettings(stop_smoothing=weight)


def test_a_spike_does_not_end_a_run_whose_raw_value_still_improves():
    spiky = [4.0, 10.0, 4.1, 3.9]  # smoothed 4, 7, 5.55, 4.725: its least is epoch 1
    assert epochs_since_best(spiky, 0.5) == 0  # the raw value's new best counts
    assert epochs_since_best([4.0, 10.0, 4.1, 4.05], 0.5) == 3  # neither improved since epoch 1
    flat = [3.0, 5.0, 3.1, 3.2, 3.3]
    assert epochs_since_best(flat, 0.5) == 4 == epochs_since_best(flat, 0.0)
