"""The pre-flight real-time gate and its in-flight hard limits, driven with numbers."""

import pytest

from gcs.mission.schema import RealtimeConfig
from gcs.run.realtime_gate import CURE, RealtimeGate


def rehearse(gate: RealtimeGate, late_s, ages_s, hz_of=(100.0, 100.0)) -> None:
    """Two seconds of hover before t = 0 at 100 Hz: each period's lateness and ODOMETRY."""
    counts = [0.0, 0.0]
    for k in range(300):
        t = -3.0 + k * 0.01
        counts = [c + h * 0.01 for c, h in zip(counts, hz_of, strict=True)]
        gate.sample(t, late_s(k), ages_s(k), [int(c) for c in counts])


def gate(**kw) -> RealtimeGate:
    return RealtimeGate(RealtimeConfig(**kw), ["A", "B"], 100.0)


def test_a_machine_that_keeps_up_passes_and_the_figures_say_so():
    g = gate()
    rehearse(g, lambda k: 0.001, lambda k: [0.004, 0.006])
    p = g.preflight()
    assert p.refusal is None
    assert p.periods == 200  # the window: the last 2 s, not the whole take-off
    assert p.deadline_miss_fraction == 0.0 and p.tick_lateness_p95_ms == pytest.approx(1.0)
    assert p.odometry_rate_fraction == {
        "A": pytest.approx(1.0, abs=0.01),
        "B": pytest.approx(1.0, abs=0.01),
    }
    assert p.odometry_age_p95_ms == {"A": pytest.approx(4.0), "B": pytest.approx(6.0)}


def test_stalls_twice_a_second_pass_but_a_starved_loop_is_refused_with_the_cure():
    g = gate()
    rehearse(g, lambda k: 0.08 if k % 50 == 0 else 0.001, lambda k: [0.005, 0.005])
    assert g.preflight().refusal is None  # 2 % of periods late: tolerated
    g = gate()
    rehearse(g, lambda k: 0.03 if k % 4 == 0 else 0.002, lambda k: [0.005, 0.005])
    why = g.preflight().refusal
    assert why is not None and why.startswith("25% of the control periods") and CURE in why
    assert "limit 5%" in why


def test_periods_overtaken_by_stalls_count_as_skipped_and_too_many_refuse():
    """A process frozen 120 ms of every 320 ms: of the periods it runs few start a period
    late, but a third of those due are never run (it crawled to its time limit in-process)."""

    def frozen(gate: RealtimeGate, every: int, lost: int) -> None:
        k = 0
        while k < 300:
            t = -3.0 + k * 0.01
            stalled = k % every == 0 and k > 0
            gate.sample(t, 0.12 if stalled else 0.001, [0.005, 0.005], [k, k])
            k += lost if stalled else 1

    g = gate()
    frozen(g, 32, 12)
    p = g.preflight()
    assert p.deadline_miss_fraction < 0.05 and p.skipped_fraction > 0.3
    why = str(p.refusal)
    assert why.startswith("3") and "were skipped, overtaken by stalls" in why and CURE in why
    g = gate()
    frozen(g, 50, 7)  # 60-70 ms twice a second: skips 12 %, and flies
    p = g.preflight()
    assert p.refusal is None and 0.05 < p.skipped_fraction < 0.2, p


def test_each_figure_past_its_limit_names_itself():
    g = gate()
    rehearse(g, lambda k: 0.0095, lambda k: [0.005, 0.005])  # late, but not a period late
    assert g.preflight().refusal is None
    g = gate(max_tick_lateness_p95_ms=5.0)
    rehearse(g, lambda k: 0.0095, lambda k: [0.005, 0.005])
    assert "started 10 ms late (p95)" in str(g.preflight().refusal)
    g = gate()
    rehearse(g, lambda k: 0.001, lambda k: [0.005, 0.005], hz_of=(100.0, 30.0))
    assert str(g.preflight().refusal).startswith("vehicle B: ODOMETRY came at 30 Hz")
    g = gate()
    rehearse(g, lambda k: 0.001, lambda k: [0.2, 0.005])
    assert str(g.preflight().refusal).startswith("vehicle A: its ODOMETRY was 200 ms old")


def test_no_period_in_the_window_is_a_refusal():
    g = gate()
    assert "0 control periods" in str(g.preflight().refusal)


def test_hard_limits_in_flight_hold_on_one_late_period_or_the_fleets_median_age():
    g = gate()
    assert g.in_flight(0.2, [0.01, 0.01, 0.01]) is None
    assert "started 600 ms late" in str(g.in_flight(0.6, [0.01, 0.01, 0.01]))
    # one vehicle gone quiet is the vehicle watch's (lost), not the fleet's
    assert g.in_flight(0.01, [0.9, 0.01, 0.01]) is None
    assert "ODOMETRY was 900 ms old (median" in str(g.in_flight(0.01, [0.9, 0.9, 0.01]))
    # one vehicle (an agent's): its silence is that vehicle lost, not the machine starved
    assert g.in_flight(0.01, [0.9]) is None
    off = gate(hold_tick_lateness_ms=0.0, hold_odometry_age_ms=0.0)
    assert off.in_flight(5.0, [5.0, 5.0]) is None
