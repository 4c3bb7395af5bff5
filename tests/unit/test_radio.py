"""The range radio (gcs.network.radio, ``[network] model = "range"``): reception by distance,
its place in the receive filter, and the mission keys."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.control.paths import PathSet, line_curve
from gcs.mission import MissionError, load_mission
from gcs.mission.schema import RadioConfig
from gcs.network.neighbours import ReceiveFilter
from gcs.network.payload import GammaMessage
from gcs.network.radio import RangeRadio, RangeSchedule, delivery_probability
from gcs.network.schedule import LinkSchedule
from tests.helpers import CONFIGS


def test_reception_falls_with_distance_through_half_at_the_range():
    cfg = RadioConfig(range_m=10.0)  # eta 2, sigma 4 dB
    d = np.array([1.0, 5.5, 10.0, 18.0, 60.0])
    p = delivery_probability(d, cfg)
    assert np.all(np.diff(p) < 0)
    assert p[2] == pytest.approx(0.5)
    assert p[1] == pytest.approx(0.9, abs=0.01) and p[3] == pytest.approx(0.1, abs=0.01)
    assert p[0] > 0.999 and p[4] < 1e-3
    # a sharper edge with less shadowing, the same half-way point
    sharp = delivery_probability(d, RadioConfig(range_m=10.0, shadowing_db=1.0))
    assert sharp[1] > p[1] and sharp[3] < p[3] and sharp[2] == pytest.approx(0.5)


def paths() -> PathSet:
    """A stands still, B closes on it from 20 m to 2 m."""
    a = line_curve(np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, 2.0]))
    b = line_curve(np.array([20.0, 0.0, 2.0]), np.array([2.0, 0.0, 2.0]))
    return PathSet([a, b], 10.0)


def test_the_filter_drops_each_message_by_its_distance_at_the_senders_gamma():
    m = load_mission(CONFIGS / "square_swap.toml")
    net = m.network
    sched = LinkSchedule(["A", "B"], type(net)(links=(("A", "B"),)))
    radio = RangeRadio(paths(), RadioConfig(range_m=10.0))
    got = {}
    for gamma in (0.0, 10.0):  # B 20 m away, then 2 m
        filt = ReceiveFilter(sched, 0.0, 0.0, seed=1, radio=radio)
        for k in range(4000):
            filt.offer(0, GammaMessage("B", k, 0.0, gamma, 1.0), 0.0)
        got[gamma] = filt.accepted / 4000
        assert filt.dropped_range == 4000 - filt.accepted
    p_far = float(delivery_probability(20.0, radio.cfg))
    assert abs(got[0.0] - p_far) < 0.03 and got[10.0] > 0.99
    # the links as shown: in range at the end, not at the start
    view = RangeSchedule(sched, radio)
    assert not view.adjacency(0.0)[0, 1] and view.adjacency(10.0)[0, 1]


def test_range_keys_need_the_range_model_and_are_checked(tmp_path):
    base = (CONFIGS / "square_swap.toml").read_text()
    for extra, key in (
        ("range_m = 5.0\n", "network.range_m"),
        ('model = "radio"\n', "network.model"),
        ('model = "range"\nrange_m = 0.0\n', "network.range_m"),
        ('model = "range"\nrange_m = 9.0\nshadowing_db = 0.0\n', "network.shadowing_db"),
    ):
        p = tmp_path / "m.toml"
        p.write_text(base.replace("[network]\n", "[network]\n" + extra))
        with pytest.raises(MissionError, match=key.replace(".", r"\.")):
            load_mission(p)
    p.write_text(base.replace("[network]\n", '[network]\nmodel = "range"\n'))
    with pytest.raises(MissionError, match=r"network\.range_m.*required"):
        load_mission(p)  # the radio's own: no default
    p.write_text(base.replace("[network]\n", '[network]\nmodel = "range"\nrange_m = 30.0\n'))
    assert load_mission(p).network.radio == RadioConfig(30.0, 2.0, 4.0)
