"""gamma exchange: payloads, link schedule, receive-side loss and delay, neighbour estimates."""

import math

import numpy as np
import pytest

from gcs.mission.schema import DropoutConfig, NetworkConfig
from gcs.network.neighbours import NeighbourTable, ReceiveFilter
from gcs.network.payload import GammaMessage, PayloadError, decode, encode, gamma_key
from gcs.network.schedule import LinkSchedule

NAMES = ["A", "B", "C"]


def test_payload_round_trip_and_rejects():
    m = GammaMessage("A", 7, 1.25, 1.2, 0.98)
    assert decode(encode(m)) == m
    wire = encode(m)
    for bad in (wire[:-1], b"XX" + wire[2:], wire[:2] + b"\x09" + wire[3:], b"", wire + b"x"):
        with pytest.raises(PayloadError):
            decode(bad)
    with pytest.raises(PayloadError):
        decode(encode(GammaMessage("A", 1, 0.0, math.nan, 1.0)))


def test_schedule_dropouts_and_repeats():
    net = NetworkConfig(
        links=(("A", "B"), ("B", "C")),
        dropouts=(
            DropoutConfig(("A", "B"), 1.0, 2.0),
            DropoutConfig(None, 5.0, 5.5, every_s=2.0),
        ),
    )
    s = LinkSchedule(NAMES, net)
    assert s.up(0.5, 0, 1) and not s.up(1.5, 0, 1) and s.up(2.0, 0, 1)
    assert not s.up(0.0, 0, 2)  # not in the base graph
    for t in (5.0, 5.4, 7.2, 9.1):
        assert not s.adjacency(t).any()
    assert s.adjacency(6.0)[1, 2] and s.adjacency(4.9)[0, 1]


def test_receive_filter_loss_delay_and_schedule():
    net = NetworkConfig(links=(("A", "B"),), dropouts=(DropoutConfig(("A", "B"), 10.0, 20.0),))
    sched = LinkSchedule(NAMES[:2], net)
    f = ReceiveFilter(sched, loss_probability=0.3, delay_s=0.05, seed=1)
    for k in range(2000):
        f.offer(1, GammaMessage("A", k + 1, 0.0, 0.0, 1.0), t_now=1.0)
    assert f.due(1.04) == []
    got = f.due(1.05)
    assert abs(len(got) / 2000 - 0.7) < 0.04 and f.dropped_loss == 2000 - len(got)
    f.offer(1, GammaMessage("A", 9999, 15.0, 0.0, 1.0), t_now=15.0)
    assert f.dropped_link == 1 and f.due(16.0) == []


def test_neighbour_table_extrapolates_and_goes_stale():
    t = NeighbourTable(NAMES, extrapolate=True, stale_after_s=0.5)
    assert t.receive(0, GammaMessage("B", 1, 2.0, 2.0, 1.0), t_now=2.0)
    assert not t.receive(0, GammaMessage("B", 1, 2.0, 5.0, 1.0), t_now=2.1)  # replayed seq
    e = t.estimates(2.3)
    assert e.linked[0, 1] and not e.linked[0, 2] and not e.linked[1, 0]
    assert np.isclose(e.gamma_hat[0, 1], 2.3)  # gamma_j + gamma_dot_j * age
    assert not t.estimates(2.51).linked[0, 1]
    t.forget(1)
    assert not t.estimates(2.1).linked[0, 1]


def test_authenticated_payloads():
    key = gamma_key(bytes(range(32)))
    m = GammaMessage("B", 12, 3.5, 3.4, 1.01)
    wire = encode(m, key)
    assert decode(wire, key) == m
    for data, kind in [
        (encode(m), "unauthenticated"),  # version 1 while a key is set
        (encode(m, gamma_key(bytes(32))), "bad MAC"),  # another key
        (wire[:-1] + bytes([wire[-1] ^ 1]), "bad MAC"),
        (wire[:4] + bytes([wire[4] ^ 0x40]) + wire[5:], "bad MAC"),  # another sequence number
        (wire[:-3], "malformed"),
    ]:
        with pytest.raises(PayloadError) as exc:
            decode(data, key)
        assert exc.value.kind == kind


def test_boot_watch_tells_a_restart_from_jitter_and_stray_datagrams():
    from gcs.run.bootwatch import BootWatch

    w = BootWatch(confirm=5, tolerance_s=2.0)
    rng = np.random.default_rng(3)
    local = 100.0
    for k in range(2000):  # 400 Hz samples with up to 0.3 s of arrival jitter
        assert not w.feed(k / 400, local + k / 400 + rng.uniform(0, 0.3))
    t_end = local + 2000 / 400
    # a stray or forged sample (boot time 0.1 s) between good ones changes nothing
    for k in range(20):
        assert not w.feed(0.1 if k % 2 else 5.0 + k / 400, t_end + k / 400)
    assert w.restarts == 0
    # the autopilot restarts: boot time starts again near 0; confirmed on the 5th sample
    hits = [w.feed(0.5 + k / 400, t_end + 2.0 + k / 400) for k in range(10)]
    assert hits == [False] * 4 + [True] + [False] * 5
    assert w.restarts == 1 and w.last_jump_s == pytest.approx(6.5, abs=0.4)
    # a frozen process that goes on where its clock stopped: a new offset, no restart
    t_stop = t_end + 2.0 + 10 / 400
    hits = [w.feed(0.5 + 10 / 400 + k / 400, t_stop + 3.0 + k / 400) for k in range(10)]
    assert not any(hits) and w.restarts == 1
    assert not w.feed(0.5 + 20 / 400, t_stop + 3.0 + 10 / 400)  # the new offset holds


def test_a_session_outage_takes_down_every_link_of_its_vehicle():
    from gcs.mission.schema import SessionOutageConfig

    net = NetworkConfig(
        links=(("A", "B"), ("B", "C"), ("A", "C")),
        session_outages=(SessionOutageConfig("B", 1.0, 2.0),),
    )
    s = LinkSchedule(NAMES, net)
    assert list(s.session_down(1.5)) == [False, True, False]
    adj = s.adjacency(1.5)
    assert not adj[1].any() and not adj[:, 1].any() and adj[0, 2]
    assert not s.up(1.5, 0, 1) and s.up(1.5, 0, 2) and s.up(2.0, 0, 1)
    assert s.adjacency(0.5)[0, 1] and not s.session_down(2.0).any()
