"""The live separation watch of gcs run: one line when a pair comes within the limit, one when
it is apart again, with the closest distance; no chatter at the limit."""

import numpy as np
import pytest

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


def test_a_pair_below_the_hold_limit_is_one_breach_said_once():
    w = SeparationWatch(["A", "B", "C"], limit_m=1.0, hold_m=0.5)
    x = np.array([[0.0, 0, 1], [3.0, 0, 1], [0.0, 3, 1]])
    assert w.update(0.0, x) == [] and w.breach is None
    x[1, 0] = 0.6  # within the warning limit, above the hold limit
    assert [ln.split(" within ")[0] for ln in w.update(0.1, x)] == ["separation: vehicles A and B"]
    assert w.breach is None
    x[1, 0], x[2, 1] = 0.45, 0.4  # A-B at 0.45 m and A-C at 0.40 m: the closer pair is named
    lines = w.update(0.2, x)
    assert lines[0] == (
        "separation: vehicles A and C 0.400 m apart at mission t = 0.20 s, below "
        "mission.hold_separation_m = 0.5: holding the fleet"
    )
    assert w.breach is not None and w.breach.pair == ("A", "C") and w.breach.t == 0.2
    assert not any("holding the fleet" in ln for ln in w.update(0.3, x))  # said once
    # a hold limit alone (no warning limit) still watches
    solo = SeparationWatch(["A", "B"], limit_m=0.0, hold_m=0.5)
    assert solo.update(0.0, np.array([[0.0, 0, 1], [0.3, 0, 1]]))[0].endswith("holding the fleet")


def test_the_hold_limit_must_be_below_the_warning_limit(tmp_path):
    from gcs.mission import MissionError, load_mission
    from tests.helpers import CONFIGS

    text = (CONFIGS / "square_swap.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[mission]\n", "[mission]\nhold_separation_m = 1.0\n"))
    with pytest.raises(MissionError, match=r"mission.hold_separation_m: must be below "):
        load_mission(bad)
    ok = tmp_path / "ok.toml"
    ok.write_text(text.replace("[mission]\n", "[mission]\nhold_separation_m = 0\n"))
    assert load_mission(ok).mission.hold_separation_m == 0.0
