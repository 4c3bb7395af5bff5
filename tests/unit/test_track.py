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


def test_the_first_passage_counts_and_one_already_past_the_point_has_none():
    """A vehicle that moves slowly wanders back over the point by its position error and
    passes it again: the first passage is its passage. One whose progress starts beyond the
    point (square_swap's A, 2 m off its path, is nearest its 30 % mark at t = 0) never passes
    it from below."""
    t = np.arange(0.0, 6.0, 0.01)
    wander = t + np.where((t > 3.2) & (t < 3.6), -0.5, 0.0)  # past 3.0 at 3.0, back, on again
    ahead = 3.6 - 0.1 * t
    got = passage_times(np.stack([wander, ahead], axis=1), t, np.array([3.0]))
    assert abs(got[0, 0] - 3.0) < 0.011 and np.isnan(got[0, 1])


def test_steps_without_a_position_are_skipped_not_taken_for_a_passage():
    t = np.arange(0.0, 5.0, 0.5)
    p = t.copy()
    p[4:6] = np.nan  # t = 2.0 and 2.5: no position (a lost telemetry stretch)
    got = passage_times(p[:, None], t, np.array([2.2]))
    assert got[0, 0] == 3.0  # first seen past it at 3.0 s, after the gap
