"""The live separation watch of gcs run: one line when a pair comes within the limit, one when
it is apart again, with the closest distance; no chatter at the limit."""

import numpy as np

from gcs.fleet.separation import SeparationWatch


def test_one_line_in_one_line_out_with_the_closest_distance():
    w = SeparationWatch(["A", "B", "C"], limit_m=1.0)
    far = np.array([[0.0, 0, 1], [3.0, 0, 1], [0.0, 3, 1]])
    assert w.update(0.0, far) == []
    lines = []
    for k, gap in enumerate(
        [0.95, 0.7, 1.02, 0.99, 1.05, 1.2]
    ):  # 1.02-1.05: inside the re-arm band
        x = far.copy()
        x[1, 0] = gap
        lines += w.update(0.1 * (k + 1), x)
    assert lines == [
        "separation: vehicles A and B within 0.95 m at mission t = 0.10 s "
        "(mission.min_separation_m = 1)",
        "separation: vehicles A and B apart again at mission t = 0.60 s after 0.50 s, "
        "closest 0.70 m",
    ]
    assert w.events == 1
    # an unknown position (NaN row) is left out; a limit of 0 watches nothing
    x = far.copy()
    x[2] = np.nan
    assert w.update(1.0, x) == []
    assert SeparationWatch(["A", "B"], 0.0).update(0.0, np.zeros((2, 3))) == []
