"""The paper's scenario flown by ``gcs sim``: the figures the issue asks for, measured.

square_swap (Figs. 4-6), the dropout / loss / rate-loop / gust variant, the held-back vehicle
with TCPF against the clock baseline, exponential decay of the PF errors with an ideal inner
loop (Lemma 1) and the ultimate error shrinking with the autopilot lag (Lemma 2, Remark 2).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.cli import main
from gcs.fleet.plan import build_plan
from gcs.flightlog import FlightLog, read_log
from gcs.summary import LOG_COLUMNS, build_summary, nominal_arrivals
from tests.helpers import (
    CONFIGS,
    fly,
    fly_batch,
    fly_log,
    mission,
    with_coordination,
    with_gains,
    with_vehicle_params,
)

pytestmark = pytest.mark.slow  # flies whole missions or real processes (pyproject.toml)


def coordinated(log: FlightLog) -> np.ndarray:
    return np.any(log.phase == "coordinated", axis=1)


def last_arrival(s: dict[str, Any]) -> float:
    return max(v["arrival_time_s"] for v in s["vehicles"].values())


def check_paper_figures(
    s: dict[str, Any], log: FlightLog, settle_s: float, gamma_dot_tol: float = 0.01
) -> None:
    assert s["status"] == "completed"
    assert s["arrival_spread_s"] < 0.1
    assert s["gamma_spread_final"] < 1e-3
    assert s["min_separation_m"] > 0.5
    for v in s["vehicles"].values():
        assert v["final_position_error_m"] < 0.05
    c = coordinated(log)
    late = c & (log.t >= settle_s)
    dev = np.abs(log.num["gamma_dot"][late] - 1.0)
    assert dev.max() < gamma_dot_tol, f"gamma_dot off by {dev.max():.4f} after t = {settle_s} s"


@pytest.fixture(scope="module")
def square_swap() -> tuple[dict[str, Any], FlightLog]:
    """The paper's scenario on the paper's vehicle model: eq 1 has no drag."""
    return fly_log(with_vehicle_params(mission("square_swap"), drag_n_s_per_m=0.0))


def test_square_swap_meets_the_paper_figures(square_swap):
    s, log = square_swap
    check_paper_figures(s, log, settle_s=5.0)
    # vehicle A's initial error makes its gamma_dot leave 1 at first (Fig. 4); only a little,
    # since every path starts at rest, where alpha_1 and alpha_2 of eq 29 vanish
    c = coordinated(log)
    a = log.names.index("A")
    early = c & (log.t < 5.0)
    assert np.abs(log.num["gamma_dot"][early, a] - 1.0).max() > 0.005


def test_a_flight_that_crosses_a_limit_of_the_mission_is_degraded(square_swap):
    """The same flight judged against tighter limits: the figures stay, the status and the
    warnings say what was crossed (the paper's flight keeps 2.26 m apart)."""
    s, log = square_swap
    assert s["status"] == "completed" and s["warnings"] == []
    m = mission("square_swap")
    paths = build_plan(m).paths
    worst = [v["max_position_error_settled_m"] for v in s["vehicles"].values()]
    limit = 0.5 * (min(worst) + max(worst))  # some vehicles cross it, not all
    sec = dataclasses.replace(m.mission, min_separation_m=2.5, max_path_error_m=limit)

    def judged(status: str) -> dict[str, Any]:
        return build_summary(
            log,
            paths,
            status=status,
            mode="sim",
            coordination="tcpf",
            section=sec,
            sim_time_s=0.0,
            wall_time_s=0.0,
        )

    again = judged("completed")
    assert again["status"] == "degraded"
    # gcs sim's summary is computed from the steps in memory; log.csv, read back here, holds
    # them to 12 significant digits
    assert again["min_separation_m"] == pytest.approx(s["min_separation_m"], abs=1e-9)
    off = [n for n, v in s["vehicles"].items() if v["max_position_error_settled_m"] > limit]
    assert 0 < len(off) < 4 and len(again["warnings"]) == 1 + len(off)
    assert "came within 2.26 m" in again["warnings"][0]
    assert "(mission.min_separation_m = 2.5)" in again["warnings"][0]
    assert all(f"vehicle {n} was" in " ".join(again["warnings"]) for n in off)
    # an aborted flight stays aborted whatever it crossed
    aborted = judged("aborted")
    assert aborted["status"] == "aborted" and aborted["warnings"] == again["warnings"]


def test_schedule_slip_is_the_arrival_against_the_nominal_one(square_swap):
    s, _ = square_swap
    m = mission("square_swap")
    nominal = nominal_arrivals(build_plan(m).paths, m.mission.arrival_radius_m)
    # a septic path comes within 0.15 m of its end at 10.011 s of its 12
    assert np.allclose(nominal, 10.011, atol=2e-3)
    for i, v in enumerate(s["vehicles"].values()):
        assert v["schedule_slip_s"] == pytest.approx(v["arrival_time_s"] - nominal[i], abs=1e-9)
        assert abs(v["schedule_slip_s"]) < 0.1  # the paper's fleet keeps the schedule


def test_the_figures_against_the_truth_tell_the_estimate_from_the_coordination(square_swap):
    """summary.json's ``truth``: the position figures of the simulated truth beside those of
    the estimate the law flew on. With the true state reported (the paper's assumption) they
    are the estimate's; with PX4 EKF2's errors (4-7 cm, wandering over ~1 s) the vehicles
    follow their estimates, so the truth strays from the paths by those errors and the arrival
    instants at the paths' slow ends by tenths of a second, while the passages of the paths'
    fast middles, the coordination, stay within a fraction of that (measured: arrival spread
    0.33 s of the estimate, 0.65 s of the truth; passage spread 0.12 s and 0.17 s; 0.002 s with
    the true state)."""
    s, _ = square_swap
    t = s["truth"]
    for key in ("arrival_spread_s", "passage_spread_s", "max_position_error_settled_m"):
        assert t[key] == s[key], key
    assert s["passage_spread_s"] < 0.01
    m = with_vehicle_params(mission("square_swap"), autopilot="rate_loop", estimator="ekf2")
    e, _ = fly_log(m)
    et = e["truth"]
    assert e["status"] == "completed"
    assert et["max_position_error_settled_m"] > e["max_position_error_settled_m"] + 0.02
    assert et["arrival_spread_s"] > 0.3
    assert et["passage_spread_s"] < 0.5 * et["arrival_spread_s"]
    assert e["passage_spread_s"] < 0.75 * e["arrival_spread_s"]
    for name, v in et["vehicles"].items():
        assert v["final_position_error_m"] < 0.2, name


def test_square_swap_with_the_sih_drag_meets_them_too(tmp_path):
    """The shipped mission on the PX4 SIH-like vehicle (linear drag 1 N per m/s): the drag is
    fed forward and what is left is estimated (gains.disturbance), so the fleet neither crawls
    nor races. Without both, the steady lag of ~c |v| / k_x is read as "behind" by eq 29."""
    s, log = fly_log(mission("square_swap"))
    # A's initial transient decays later (gamma_dot off by 0.031 at 5 s, 0.014 at 6 s, 0.005
    # at 7 s, against 0.0065 at 5 s without drag): the drag adds c to k_v in its approach
    check_paper_figures(s, log, settle_s=7.0, gamma_dot_tol=0.01)
    # the paper's law on the same vehicle: neither feedforward nor estimate
    m = with_gains(mission("square_swap"), drag_feedforward=False, disturbance="none")
    s_paper, log_p = fly_log(m)
    late = coordinated(log_p) & (log_p.t >= 5.0)
    assert np.nanmin(log_p.num["gamma_dot"][late]) < 0.8  # it crawls
    assert s_paper["sim_time_s"] > s["sim_time_s"] + 2.0


def test_steady_wind_on_one_vehicle_neither_stalls_nor_biases_the_fleet(tmp_path):
    """square_swap_wind.toml: B in a steady 2 N wind throughout. With the force observer (the
    default) the fleet arrives as without wind; eq 27 as printed leaves e_x ~ F / k_x, which
    eq 29 reads as lag, and the fleet crawls (66 s in gcs variants, not flown here: the drag
    test above shows the crawl); the integral of e_x removes the bias too, later and with more
    overshoot (docs/results.md, "Steady wind")."""
    # side by side in one batch (each bit for bit as flown alone): only the wind differs
    windy = mission("square_swap_wind")
    calm = dataclasses.replace(windy, disturbances=())
    (windless, _), (wind, _) = fly_batch([calm, windy])
    assert wind["status"] == "completed" and wind["arrival_spread_s"] < 0.1
    assert abs(last_arrival(wind) - last_arrival(windless)) < 0.5
    assert wind["vehicles"]["B"]["max_position_error_settled_m"] < 0.1
    assert all(v["final_position_error_m"] < 0.05 for v in wind["vehicles"].values())
    integral, _ = fly_log(with_gains(mission("square_swap_wind"), disturbance="integral"))
    assert integral["status"] == "completed"
    assert integral["vehicles"]["B"]["max_position_error_settled_m"] < 0.1


@pytest.fixture(scope="module")
def dropouts(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    """square_swap_dropouts flown once by gcs sim for the tests that read its flight: its
    summary and its folder (log.csv; gcs sim's determinism is tests/unit/test_foxglove.py's)."""
    out = tmp_path_factory.mktemp("dropouts")
    return fly(mission("square_swap_dropouts"), out), out


def test_dropout_loss_lag_gust_mission_meets_them_too(dropouts):
    s, out = dropouts
    log = read_log(out / "log.csv")
    # after the gust (5-7 s) and the last dropout have been absorbed
    c = np.flatnonzero(coordinated(log))
    # the rate loop's tracking errors keep alpha_bar, and so gamma_dot - 1, at about 0.013
    check_paper_figures(s, log, settle_s=float(log.t[c[-1]]) - 0.5, gamma_dot_tol=0.02)
    assert s["network"]["gamma_dropped_by_loss"] > 0
    assert s["network"]["gamma_dropped_by_schedule"] > 0
    # the rate loop has real tracking errors (eqs 15-18), measured by the simulator
    assert all(v["tracking_bounds"]["delta_p_rad_s"] > 0 for v in s["vehicles"].values())


def with_network(m: Any, **kw: Any) -> Any:
    return dataclasses.replace(m, network=dataclasses.replace(m.network, **kw))


def test_coordination_degrades_gracefully_through_loss_and_delay():
    """The dropout mission at up to 50 % loss and 200 ms delay still arrives together: the
    consensus gains are scaled down with the age of the neighbours' gamma (delay_ref_s). The
    three networks fly side by side in one batch (each bit for bit as flown alone)."""
    nets = [(0.5, 0.03), (0.2, 0.2), (0.5, 0.2)]
    m = mission("square_swap_dropouts")
    runs = [with_network(m, loss_probability=p, delay_s=d) for p, d in nets]
    for (loss, delay), (s, _) in zip(nets, fly_batch(runs), strict=True):
        assert s["status"] == "completed", (loss, delay)
        assert s["arrival_spread_s"] < 0.1 and s["gamma_spread_final"] < 0.02, (loss, delay)
        assert s["min_separation_m"] > 1.0
        assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())


def test_without_delay_scaling_200_ms_leaves_the_consensus_ringing(tmp_path):
    """The peer runs of the delay scaling, side by side at 50 % loss and 200 ms: with the
    gamma_ddot bound lifted, so that only the consensus law differs, fixed gains leave the
    fleet's gamma a quarter second apart when the last vehicle reaches the end, the scaled
    gains under 0.02 s. (The default bound on |gamma_ddot| also caps the ringing of fixed
    gains at this delay, to about 0.016 s; at 300 ms they ring through it, docs/results.md.)"""
    m = with_network(mission("square_swap_dropouts"), loss_probability=0.5, delay_s=0.2)
    m = with_coordination(m, gamma_ddot_max=1000.0)
    scaled, _ = fly_log(m)
    fixed, _ = fly_log(with_coordination(m, delay_ref_s=0.0))
    assert scaled["gamma_spread_final"] < 0.02
    assert fixed["gamma_spread_final"] > 0.1
    assert fixed["gamma_spread_final"] > 5.0 * scaled["gamma_spread_final"]


def max_attitude_error(log: FlightLog) -> float:
    """Largest |e_R| in the coordinated phase once A's initial error is absorbed (t > 2 s)."""
    e = np.linalg.norm(log.vec("eR")[coordinated(log) & (log.t > 2.0)], axis=2)
    return float(np.nanmax(e))


def test_commanded_v_dot_flies_through_50_ms_of_command_delay(tmp_path):
    """omega_D from the commanded acceleration (gains.v_dot, the default) against the measured
    attitude (DESIGN.md's form), with the PX4-like rate loop and its command delay raised from
    10 ms: the first still meets the figures at 50 ms, the second loses the attitude at 30 ms."""
    m = mission("square_swap_dropouts")
    s, log = fly_log(with_vehicle_params(m, command_delay_s=0.05))
    assert s["status"] == "completed" and s["arrival_spread_s"] < 0.1
    assert all(v["final_position_error_m"] < 0.05 for v in s["vehicles"].values())
    assert max_attitude_error(log) < 0.5
    att = dataclasses.replace(m, gains=dataclasses.replace(m.gains, v_dot="attitude"))
    _, att_log = fly_log(with_vehicle_params(att, command_delay_s=0.03))
    assert max_attitude_error(att_log) > 0.5


def test_tcpf_keeps_a_held_back_fleet_together(tmp_path):
    m = mission("square_swap_held")
    tcpf, _ = fly_log(m)
    clock, _ = fly_log(with_coordination(m, mode="clock"))
    assert tcpf["status"] == "completed" and tcpf["warnings"] == []
    # the clock flies on without B: the summary says what that cost. The keep-apart barrier
    # brakes A behind the held B (1.38 m apart, A 1.04 m off its path, measured); without it
    # A comes within 0.84 m of B
    assert clock["status"] == "degraded"
    assert clock["min_separation_m"] > m.mission.min_separation_m
    assert any(w.startswith("vehicle A was") for w in clock["warnings"])
    assert any(w.startswith("vehicle B was") for w in clock["warnings"])
    unkept = dataclasses.replace(m, mission=dataclasses.replace(m.mission, keep_apart_m=0.0))
    clock_unkept, _ = fly_log(with_coordination(unkept, mode="clock"))
    assert any(w.startswith("vehicles A and B came within") for w in clock_unkept["warnings"])
    assert tcpf["progress_spread_max_s"] < 0.5 * clock["progress_spread_max_s"]
    assert tcpf["min_separation_m"] > clock["min_separation_m"] + 0.5
    # the paper's literal law does not (DESIGN section 2): measured, not assumed
    literal, _ = fly_log(
        with_coordination(m, reference="literal", a=1.0, b=2.0, d=0.0, alpha_scale=1.0)
    )
    assert literal["progress_spread_max_s"] > 0.8 * clock["progress_spread_max_s"]


def test_on_time_schedule_catches_up_with_the_clock_after_a_hold(tmp_path):
    """coordination.schedule = "on_time": the held fleet still arrives together, and after B's
    release catches up with the mission clock as far as gamma_dot <= 2 and |gamma_ddot| <= 1
    allow; gcs check's prediction of the earliest arrival is a lower bound that holds."""
    from gcs.check import check_report

    held = mission("square_swap_held")
    relative, _ = fly_log(held)
    on_time_m = with_coordination(held, schedule="on_time")
    on_time, _ = fly_log(on_time_m)
    assert on_time["status"] == "completed" and on_time["warnings"] == []
    assert on_time["arrival_spread_s"] < 0.1
    assert on_time["progress_spread_max_s"] < 1.0
    assert on_time["min_separation_m"] > 1.5
    assert all(v["final_position_error_m"] < 0.05 for v in on_time["vehicles"].values())
    # measured: 13.76 s relative, 11.42 s on time (the schedule's arrival is 10.01 s)
    assert last_arrival(on_time) < last_arrival(relative) - 2.0
    sched = check_report(on_time_m)["schedule"]
    assert sched["predicted_arrival_s"] <= last_arrival(on_time) + 0.02
    assert last_arrival(on_time) < sched["predicted_arrival_s"] + 0.5
    # and without a hold the on-time fleet keeps the schedule (the relative one, pushed by
    # A's initial error, arrives 0.28 s early)
    plain, _ = fly_log(with_coordination(mission("square_swap"), schedule="on_time"))
    assert all(abs(v["schedule_slip_s"]) < 0.05 for v in plain["vehicles"].values())
    assert plain["arrival_spread_s"] < 0.1


def v_pf(log: FlightLog, i: int, k_x: float, mass: float, c1: float) -> np.ndarray:
    from gcs.control.so3 import psi  # noqa: F401  (Psi is logged)

    ex, ev = log.vec("ex")[:, i], log.vec("ev")[:, i]
    return (
        0.5 * k_x * (ex**2).sum(1)
        + 0.5 * mass * (ev**2).sum(1)
        + log.num["psi"][:, i]
        + c1 * (ex * ev).sum(1)
    )


def test_pf_errors_decay_exponentially_with_ideal_tracking(square_swap):
    """V_PF of eq 40 for vehicle A (2 m initial error) falls exponentially (Lemma 1)."""
    _, log = square_swap
    m = mission("square_swap")
    a = log.names.index("A")
    V = v_pf(log, a, m.gains.k_x, 1.0, m.coordination.c1)
    c = coordinated(log)
    t, Vc = log.t[c], V[c]
    V0 = Vc[0]
    k = (Vc < 0.5 * V0) & (Vc > 1e-4 * V0) & (t < 4.0)
    rate, _ = np.polyfit(t[k], np.log(Vc[k]), 1)
    fit = np.exp(np.polyval([rate, np.log(Vc[k][0]) - rate * t[k][0]], t[k]))
    assert -rate > 1.0, f"decay rate {-rate:.2f} 1/s"
    # log-linear: the fit explains the decay to within a factor of 3 everywhere on the window
    assert np.all(np.abs(np.log(Vc[k] / fit)) < np.log(3.0))


def test_ultimate_error_shrinks_with_the_autopilot_lag(tmp_path):
    """Lemma 2 / Remark 2: the PF error bound is proportional to the tracking bounds delta
    (on the paper's vehicle model, eq 1, without drag)."""
    base = with_vehicle_params(mission("square_swap"), drag_n_s_per_m=0.0)
    rms, delta = [], []
    taus = (0.08, 0.04, 0.02, 0.01)
    lags = [with_vehicle_params(base, autopilot="first_order", autopilot_tau_s=t) for t in taus]
    for s, log in fly_batch(lags):  # side by side, each bit for bit as flown alone
        b = log.names.index("B")
        k = coordinated(log) & (log.t > 3.0)
        rms.append(float(np.sqrt(np.mean((log.vec("ex")[k, b] ** 2).sum(1)))))
        delta.append(s["vehicles"]["B"]["tracking_bounds"]["rms_p_rad_s"])
    assert all(x > y for x, y in zip(rms, rms[1:], strict=False)), rms
    assert all(x > y for x, y in zip(delta, delta[1:], strict=False)), delta
    assert rms[-1] < 0.35 * rms[0]


def test_cli_sim_and_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["sim", "configs/square_swap.toml", "--out", str(out), "--plot"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "status",
        "mode",
        "coordination",
        "arrival_spread_s",
        "progress_spread_max_s",
        "min_separation_m",
        "gamma_spread_final",
        "sim_time_s",
        "wall_time_s",
        "vehicles",
    ):
        assert key in summary
    assert summary["mode"] == "sim" and summary["coordination"] == "tcpf"
    for name in (
        "fig3_paths_3d",
        "fig4_gamma_dot",
        "fig5_gamma",
        "fig6_pf_errors",
        "links",
        "separation",
    ):
        png = out / f"{name}.png"
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "completed" in capsys.readouterr().out


def test_cli_sim_of_a_degraded_flight_warns_and_fails(tmp_path, capsys):
    text = (CONFIGS / "square_swap.toml").read_text(encoding="utf-8")
    bad = tmp_path / "tight.toml"
    bad.write_text(text.replace("hold_s = 2.0", "hold_s = 2.0\nmax_path_error_m = 0.02"))
    assert main(["sim", str(bad), "--out", str(tmp_path / "run")]) == 1
    out = capsys.readouterr().out
    assert out.startswith("degraded:")
    assert "warning: vehicle A was" in out and "(mission.max_path_error_m = 0.02)" in out
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["status"] == "degraded" and len(s["warnings"]) >= 1


def test_cli_check_prints_lemma_quantities(capsys):
    assert main(["check", "configs/square_swap_dropouts.toml", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    pe = {p["T_s"]: p for p in r["persistency_of_excitation"]}
    assert pe[0.5]["mu"] == 0.0  # every link is down for 0.5 s at a time
    assert pe[3.0]["mu"] > 0.0 and pe[3.0]["lambda_tc_bound"] > 0.0
    assert r["attitude_domain_ok"] and r["closest_approach"]["distance_m"] > 2.0
    assert all(p["thrust_needed_n"] < p["max_thrust_n"] for p in r["paths"].values())


def test_cli_check_says_when_an_on_time_catch_up_is_infeasible(tmp_path, capsys):
    text = (CONFIGS / "square_swap_held.toml").read_text()
    f = tmp_path / "on_time.toml"
    f.write_text(text.replace('mode = "tcpf"', 'mode = "tcpf"\nschedule = "on_time"'))
    assert main(["check", str(f)]) == 0  # flyable, only late
    out = capsys.readouterr().out
    assert "warning: on-time catch-up infeasible: after the holds the fleet arrives at" in out
    # relaxed bounds: back on the clock at the arrival (predicted 10.06 s, the schedule's 10.01)
    f.write_text(
        text.replace(
            'mode = "tcpf"',
            'mode = "tcpf"\nschedule = "on_time"\nschedule_gain = 1.0\ncatch_up_max = 3.0\n'
            "gamma_dot_max = 4.0\ngamma_ddot_max = 3.0",
        )
    )
    assert main(["check", str(f), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert not any("infeasible" in w for w in r["warnings"])
    assert r["schedule"]["predicted_lateness_s"] < 0.1
    assert r["schedule"]["catch_up_gamma_dot"] == 4.0
    # four times the path speed needs more thrust than at 1 (eq 9 along gamma_dot = 4)
    need = r["schedule"]["catch_up_thrust_n"]
    assert all(need[k] > p["thrust_needed_n"] for k, p in r["paths"].items())


def test_the_log_file_is_an_export_of_the_steps_the_summary_was_computed_from(dropouts):
    """gcs sim keeps every step in memory and computes the summary from it; log.csv read back
    gives the same arrays to its 12 significant digits, and the same summary to 1e-9."""
    m = mission("square_swap_dropouts")
    s, out = dropouts
    back = read_log(out / "log.csv")
    plan = build_plan(m)

    def summary(log: FlightLog) -> dict[str, Any]:
        return build_summary(
            log,
            plan.paths,
            status=s["status"],
            mode="sim",
            coordination="tcpf",
            section=m.mission,
            sim_time_s=s["sim_time_s"],
            wall_time_s=s["wall_time_s"],
        )

    again = summary(back)
    for k in ("arrival_spread_s", "progress_spread_max_s", "min_separation_m"):
        assert again[k] == pytest.approx(s[k], abs=1e-9)
    assert again["gamma_spread_final"] == pytest.approx(s["gamma_spread_final"], abs=1e-9)
    for name, v in s["vehicles"].items():
        assert again["vehicles"][name]["arrival_time_s"] == v["arrival_time_s"]
    # the columns a sweep keeps are all the summary reads
    assert summary(dataclasses.replace(back, num={c: back.num[c] for c in LOG_COLUMNS})) == again


def test_a_range_radio_drops_the_links_with_distance_and_the_fleet_keeps_together(tmp_path):
    """``[network] model = "range"``, range 4 m: square_swap's neighbours start and end 5 m
    apart (31 % of the messages get through there) and pass within 2.3 m of each other in the
    middle, so the links come up and go down again; the consensus still holds the fleet as
    the scripted network does (measured: passage spread 0.002 s both, 1,669 of 2,872 messages
    lost to the range; with the dropout mission's schedule and loss on top 0.144 s against
    0.113 s)."""
    import dataclasses

    from gcs.mission.schema import RadioConfig

    m = mission("square_swap")
    ranged = dataclasses.replace(
        m, network=dataclasses.replace(m.network, radio=RadioConfig(range_m=4.0))
    )
    s, log = fly_log(ranged)
    scripted, _ = fly_log(m)
    assert s["status"] == "completed"
    net = s["network"]
    assert 0.3 < net["gamma_dropped_by_range"] / (net["gamma_sent"] * 2) < 0.8
    assert net["gamma_dropped_by_range"] == net["gamma_dropped"]
    # the links as they were: A-B out of range at the start and the end, in range mid-flight
    a = log.names.index("A")
    up = [("B" in log.links_up[k][a].split("+")) for k in range(len(log.t))]
    at = {tt: up[int(np.argmin(np.abs(log.t - tt)))] for tt in (0.5, 6.0, 11.5)}
    assert at == {0.5: False, 6.0: True, 11.5: False}, at
    for key, tol in (("passage_spread_s", 0.01), ("arrival_spread_s", 0.05)):
        assert abs(s[key] - scripted[key]) < tol, (key, s[key], scripted[key])
    assert s["gamma_spread_final"] < 1e-3 and s["min_separation_m"] > 2.0
