"""gcs.track's passage times: the instants at which progress along the paths passed fixed
points of them, the figure of the coordination where the paths move fast."""

from __future__ import annotations

import numpy as np

from gcs.track import passage_times


def test_passages_are_interpolated_between_steps_and_nan_where_never_passed():
    t = np.arange(0.0, 10.0, 0.1)
    # vehicle 0 keeps the schedule, 1 runs 0.25 s late, 2 stops short at 6 s of path time
    progress = np.stack([t, t - 0.25, np.minimum(t, 6.0)], axis=1)
    got = passage_times(progress, t, np.array([5.0, 7.5]))
    np.testing.assert_allclose(got[:, :2], [[5.0, 5.25], [7.5, 7.75]], atol=1e-9)
    assert got[0, 2] == 5.0 and np.isnan(got[1, 2])


def test_a_vehicle_that_joins_its_path_ahead_and_goes_back_passes_when_it_comes_again():
    """square_swap's A stands 2 m off its path, nearest its 30 % mark: its progress starts
    high, falls while it joins the path, then rises: the passage counted is the last."""
    t = np.arange(0.0, 12.0, 0.01)
    back_then_on = np.where(t < 2.0, 3.6 - 1.5 * t, 0.6 + (t - 2.0) * 1.2)
    got = passage_times(back_then_on[:, None], t, np.array([3.0]))
    assert abs(got[0, 0] - (2.0 + 2.4 / 1.2)) < 1e-6


def test_steps_without_a_position_are_skipped_not_taken_for_a_passage():
    t = np.arange(0.0, 5.0, 0.5)
    p = t.copy()
    p[4:6] = np.nan  # t = 2.0 and 2.5: no position (a lost telemetry stretch)
    got = passage_times(p[:, None], t, np.array([2.2]))
    assert got[0, 0] == 3.0  # first seen past it at 3.0 s, after the gap
