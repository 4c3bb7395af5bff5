"""The ground monitor's pure parts: the state and summary messages on the wire, the fleet's
grid of steps from each vehicle's batches, and the fleet's status from the processes'."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs.control.so3 import expm_so3
from gcs.fleet.phase import Phase
from gcs.flightlog import NUMERIC
from gcs.monitor.assemble import FrameAssembler
from gcs.monitor.merge import merged_sections, merged_status
from gcs.network.payload import PayloadError
from gcs.network.state_payload import (
    StateBatch,
    decode_states,
    decode_summary,
    encode_states,
    encode_summary,
    monitor_key,
)

COLS = len(NUMERIC)
KEY = monitor_key(bytes(range(32)))
DT, PRE = 0.01, 2.0


def batch(sender: str, t: list[float], seq: int = 1, fleet: int = 3, value: float = 0.0):
    """Rows at mission times t, their ticks the grid's steps nearest to them."""
    rows = len(t)
    ticks = (
        np.round((np.array(t) + PRE) / DT).astype(np.int64)
        if rows and np.isfinite(t).all()
        else np.zeros(rows, dtype=np.int64)
    )
    rng = np.random.default_rng(seq)
    table = rng.normal(size=(rows, COLS)) + value
    R = expm_so3(rng.normal(size=(rows, 3)))
    up = rng.random((rows, fleet)) > 0.5
    linked = rng.random((rows, fleet)) > 0.5
    phase = np.full(rows, int(Phase.COORDINATED))
    return StateBatch(sender, seq, ticks, np.array(t), phase, table, R, up, linked)


def test_a_batch_comes_back_as_it_went_to_f32_precision():
    b = batch("A", [0.0, 0.01, 0.02], fleet=11)
    got = decode_states(encode_states(b, KEY), KEY)
    assert got.sender == "A" and got.seq == 1 and np.array_equal(got.tick, b.tick)
    assert np.array_equal(got.t, b.t) and np.array_equal(got.phase, b.phase)
    assert np.allclose(got.table, b.table, rtol=1e-6, atol=1e-6)
    assert np.allclose(got.R, b.R, atol=1e-6)
    assert np.array_equal(got.links_up, b.links_up) and np.array_equal(got.linked, b.linked)
    # a row of 43 numbers, a quaternion, t, phase and two masks: about 200 bytes
    assert len(encode_states(batch("A", [0.0] * 10))) < 10 * 210


def test_what_the_monitor_must_not_believe_is_rejected_by_kind():
    good = encode_states(batch("A", [0.0]), KEY)
    kinds = {}
    for name, data, key in (
        ("unauthenticated", encode_states(batch("A", [0.0])), KEY),
        ("bad MAC", encode_states(batch("A", [0.0]), monitor_key(b"x" * 32)), KEY),
        ("tampered", good[:30] + bytes([good[30] ^ 1]) + good[31:], KEY),
        ("short", encode_states(batch("A", [0.0]))[:-20], None),
        ("garbage", b"\x00" * 40, KEY),
        ("nan time", encode_states(batch("A", [float("nan")])), None),
    ):
        with pytest.raises(PayloadError) as exc:
            decode_states(data, key)
        kinds[name] = exc.value.kind
    assert kinds == {
        "unauthenticated": "unauthenticated",
        "bad MAC": "bad MAC",
        "tampered": "bad MAC",
        "short": "malformed",
        "garbage": "malformed",
        "nan time": "malformed",
    }


def test_a_summary_travels_signed_and_a_forged_one_is_refused():
    s = {"status": "completed", "shard": ["A"], "x": None}
    assert decode_summary(encode_summary("A", s, KEY), KEY) == ("A", s)
    with pytest.raises(PayloadError, match="unauthenticated"):
        decode_summary(encode_summary("A", s), KEY)
    with pytest.raises(PayloadError, match="malformed"):
        decode_summary(encode_summary("A", s)[:-1] + b"[", None)


def assembler(**kw):
    return FrameAssembler(["A", "B", "C"], 3, DT, PRE, lag_s=0.05, **kw)


def grid(k0: int, n: int, late_s: float = 0.0) -> list[float]:
    return [(k0 + k) * DT - PRE + late_s for k in range(n)]


def test_rows_of_vehicles_ticking_a_little_late_fall_on_one_grid():
    a = assembler()
    a.add(batch("A", grid(0, 10, 0.002)))
    a.add(batch("B", grid(0, 10, 0.004)))
    assert a.frames() == []  # C not heard yet
    a.add(batch("C", grid(0, 10)))
    frames = a.frames()
    assert len(frames) == 10  # every one has reported every step
    assert np.allclose([f.t for f in frames], grid(0, 10))
    assert all(not np.isnan(f.table).any() for f in frames)
    assert a.figures()["A"] == {"rows": 10, "filled": 0, "late": 0}


def test_a_lost_batch_is_filled_from_the_last_row_and_counted_and_a_late_one_dropped():
    a = assembler()
    for name in "ABC":
        a.add(batch(name, grid(0, 10), seq=1, value=1.0))
    a.frames()
    a.add(batch("A", grid(20, 10), seq=3, value=2.0))  # A's batch of steps 10-19 is lost
    for name in "BC":
        a.add(batch(name, grid(10, 20), seq=2, value=2.0))
    frames = a.frames()
    assert len(frames) == 20
    filled = frames[:10]
    last_of_first = batch("A", grid(0, 10), seq=1, value=1.0).table[-1]
    assert all(np.allclose(f.table[0], last_of_first, atol=1e-5) for f in filled)
    a.add(batch("A", grid(10, 10), seq=2))  # it comes after all
    assert a.figures()["A"] == {"rows": 20, "filled": 10, "late": 10}


def test_a_vehicle_not_heard_within_join_s_has_no_rows_until_it_is():
    a = assembler(join_s=0.2)
    a.add(batch("A", grid(0, 30)))
    a.add(batch("B", grid(0, 30)))
    frames = a.frames()
    assert len(frames) == 30 - 5  # the lag's 5 steps wait
    assert np.isnan(frames[0].table[2]).all() and frames[0].phase[2] == Phase.LOST
    assert not np.isnan(frames[0].table[:2]).any()
    rest = a.frames(final=True)
    assert len(rest) == 5


def test_the_fleet_completes_only_if_every_vehicle_sent_a_summary_that_did():
    names = ["A", "B", "C"]
    done = {"status": "completed", "shard": ["A", "B"]}
    assert merged_status(names, {"A": done, "C": {"status": "degraded", "shard": ["C"]}}) == (
        "completed",
        "",
    )
    status, reason = merged_status(names, {"A": done})
    assert status == "aborted" and reason == "no summary from C"
    held = {"status": "aborted", "shard": ["C"], "reason": "fleet held: the zenoh network ..."}
    assert merged_status(names, {"A": done, "C": held}) == (
        "aborted",
        "C: fleet held: the zenoh network ...",
    )


def test_counters_add_up_and_percentiles_are_the_worst_process_s():
    a = {
        "control": {"deadline_misses": 2, "latency_ms": {"p50": 5.0, "p99": 9.0, "max": 20.0}},
        "network": {"gamma_sent": 10, "gamma_rejected_by_kind": {"bad MAC": 1}},
        "vehicles_lost": {},
        "landed_at_exit": {"A": True},
    }
    c = {
        "control": {"deadline_misses": 1, "latency_ms": {"p50": 6.0, "p99": 8.0, "max": 30.0}},
        "network": {"gamma_sent": 5, "gamma_rejected_by_kind": {"bad MAC": 2, "stale": 1}},
        "vehicles_lost": {"C": "no heartbeat"},
        "landed_at_exit": {"C": False},
    }
    s = merged_sections({"A": a, "C": c})
    assert s["control"]["deadline_misses"] == 3
    assert s["control"]["latency_ms"] == {"p50": 6.0, "p99": 9.0, "max": 30.0}
    assert s["network"]["gamma_sent"] == 15
    assert s["network"]["gamma_rejected_by_kind"] == {"bad MAC": 3, "stale": 1}
    assert s["vehicles_lost"] == {"C": "no heartbeat"}
    assert s["landed_at_exit"] == {"A": True, "C": False}


def test_a_tick_late_by_most_of_a_period_is_its_own_step_with_gamma_carried_back():
    a = assembler()
    late = 0.7 * DT
    for name in "ABC":
        b = batch(name, grid(0, 10), value=1.0)
        if name == "B":  # B's ticks all came 7 ms late: rounding would put them a step on
            b = dataclasses.replace(b, t=b.t + late)
        a.add(b)
    frames = a.frames()
    assert len(frames) == 10 and a.figures()["B"] == {"rows": 10, "filled": 0, "late": 0}
    sent = batch("B", grid(0, 10), value=1.0).table
    g, gd = NUMERIC.index("gamma"), NUMERIC.index("gamma_dot")
    for k, f in enumerate(frames):
        assert f.table[1, g] == pytest.approx(sent[k, g] - sent[k, gd] * late, abs=1e-5)
