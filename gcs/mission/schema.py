"""Typed, frozen configuration of a mission. Frames: ENU metres; times in mission seconds.

Mission time t = 0 is the start of the coordinated phase; before it every vehicle arms, takes
off vertically from ``initial_position_m`` to the altitude of its path start and hovers there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from gcs.vehicle_spec import DEFAULT_AUTOPILOT, DEFAULT_ESTIMATOR, FACT, Autopilot, Estimator

Vec3 = tuple[float, float, float]

KEEP_APART_MARGIN_M = 0.1
"""How much farther than ``mission.min_separation_m`` the keep-apart barrier keeps the vehicles
by default, m: what the vehicle runs on past the barrier's own braking (its attitude and thrust
lag). On the held 16-ring it came to 0.03 m in gcs sim and gcs run (d_s 1.6 m, 1.57 m flown),
with two or three links on either side to 0.1-0.2 m (docs/results.md, "Large sparse fleets")."""


@dataclass(frozen=True)
class MissionSection:
    name: str
    """Mission name (used in zenoh key expressions and output folders)."""
    duration_s: float
    """Nominal t_f: every path is parameterized by gamma in [0, duration_s], s."""
    control_rate_hz: float = 100.0
    """Rate of the TCPF control step, Hz."""
    arrival_radius_m: float = 0.15
    """A vehicle has arrived when first within this distance of its end point, m."""
    hold_s: float = 2.0
    """Hover at the end point after every gamma reached duration_s, s."""
    heading_deg: float = 0.0
    """psi_d, ENU, from +x towards +y, degrees."""
    end: Literal["land", "hover"] = "land"
    """What the fleet does after the hold."""
    timing: Literal["quintic", "septic"] = "septic"
    """Rest-to-rest timing law composed with every path (see gcs.control.paths)."""
    takeoff_speed_mps: float = 0.8
    """Mean climb rate of the take-off before t = 0, m/s."""
    settle_s: float = 1.5
    """Hover between the end of the take-off and t = 0, s."""
    land_speed_mps: float = 0.5
    """Mean descent rate of the landing, m/s."""
    min_separation_m: float = 1.0
    """Two vehicles closer than this in the coordinated phase make the flight ``degraded``
    (gcs.summary), m."""
    max_path_error_m: float = 0.5
    """A vehicle farther than this from x_d(gamma) in the coordinated phase, once the initial
    errors are absorbed (t >= 3 s), makes the flight ``degraded`` (gcs.summary), m."""
    hold_separation_m: float = 0.5
    """Two vehicles closer than this in the coordinated phase of ``gcs run``: the fleet is
    held (every vehicle switched to the autopilot's Hold, then landed where it is) and the
    flight ``aborted``, m; 0: never. Below ``min_separation_m``. ``gcs sim`` reports it."""
    keep_apart_m: float | None = None
    """d_s of the keep-apart barrier (gcs.control.keep_apart): each vehicle in the
    coordinated phase brakes so as to stay this far from every other vehicle, m; 0: off;
    None (not given): ``min_separation_m`` + KEEP_APART_MARGIN_M."""
    keep_apart_rate: float = 3.0
    """omega of the keep-apart barrier, 1/s: a closing of v m/s stops within v/omega m."""

    @property
    def keep_apart_distance_m(self) -> float:
        """The keep-apart barrier's d_s as flown, m (0: off)."""
        if self.keep_apart_m is not None:
            return self.keep_apart_m
        return self.min_separation_m + KEEP_APART_MARGIN_M if self.min_separation_m > 0 else 0.0


@dataclass(frozen=True)
class CoordinationConfig:
    mode: Literal["tcpf", "clock"] = "tcpf"
    """``tcpf``: eq 29; ``clock``: gamma = t for every vehicle (the clock baseline)."""
    a: float = 20.0
    """Consensus gain of eq 29, 1/s^2 (the paper's example: 1)."""
    b: float = 2.0
    """Damping of gamma_dot - 1 in eq 29, 1/s."""
    d: float = 4.0
    """Consensus damping on (L gamma_dot)_i, 1/s (0: the paper's law)."""
    c1: float = 0.5
    """c1 of alpha_1, alpha_2 in eq 29."""
    gamma_rate_hz: float = 20.0
    """How often each vehicle shares gamma, Hz."""
    reference: Literal["literal", "chain_rule"] = "chain_rule"
    """Velocity reference: the paper's e_v = x_d' - v ("literal"), or e_v = x_d' gamma_dot - v
    with the feedforward x_d'' gamma_dot^2 + x_d' gamma_ddot ("chain_rule")."""
    alpha_scale: float = 3.0
    """Scale on alpha_bar in eq 29 (1 is the paper's law)."""
    gamma_dot_min: float = 0.0
    """Lower bound on gamma_dot (the paper has none)."""
    gamma_dot_max: float = 2.0
    """Upper bound on gamma_dot."""
    gamma_ddot_max: float = 1.0
    """Bound on |gamma_ddot|, 1/s (not in the paper): how fast a vehicle may speed up or slow
    down its virtual time, e.g. when it rejoins a graph that ran ahead of it. At 1 the path's
    own acceleration x_d' gamma_ddot stays under 1.5 m/s^2 on the example missions (|x_d'| <=
    1.5 m/s), and the fade towards a gamma_dot bound keeps gamma_dddot under 2 * 1^2 / 0.25 =
    8 1/s^2."""
    alpha_filter_s: float = 0.0
    """Low-pass time constant on alpha_bar in eq 29, s (0: none, the paper's law)."""
    delay_ref_s: float = 0.15
    """tau_ref: consensus gains a, d are scaled down by (tau_ref / tau)^2, tau_ref / tau once
    the age tau of the neighbours' gamma exceeds it, s (0: no scaling, the paper's law)."""
    schedule: Literal["relative", "on_time"] = "relative"
    """"relative" (the paper): the fleet arrives together, late by whatever held it back;
    "on_time": after a delay it also catches up with the mission clock, gamma -> t, at a
    speed-up of at most ``catch_up_max`` (gcs.control.coordination.schedule_term)."""
    schedule_gain: float = 0.5
    """k_t of the on-time term, 1/s: the mean gamma returns to t critically damped at b / 4."""
    catch_up_max: float = 1.0
    """The largest gamma_dot - 1 the on-time term asks for (gamma_dot_max still applies)."""
    extrapolate: bool = True
    """Estimate a neighbour's gamma now as gamma_j + gamma_dot_j (t - t_sent)."""
    stale_after_s: float = 0.5
    """A neighbour heard from longer ago than this counts as disconnected, s."""


@dataclass(frozen=True)
class GainsConfig:
    k_x: float = 6.0
    """Position gain, N/m (1 kg vehicle)."""
    k_v: float = 4.5
    """Velocity gain, N s/m."""
    k_R: float = 4.0
    """Attitude gain of eq 28 about body x and y, 1/s."""
    k_R_yaw: float = 0.5
    """Attitude gain of eq 28 about body z, 1/s: 2 k_R_yaw = 1/s is what PX4's yaw-rate loop
    (tau ~ 0.45 s after ~0.1 s of dead time) follows without a limit cycle; 2 k_R = 8/s there
    cycles with a period of ~1.4 s."""
    v_dot: Literal["commanded", "attitude"] = "commanded"
    """The v_dot in dA/dt for omega_D: "commanded" (A/m - g e3, robust to delay) or
    "attitude" ((f/m) b3 - g e3 with the measured b3)."""
    drag_feedforward: bool = True
    """Feed the vehicles' linear drag (vehicle.drag_n_s_per_m) forward in A (not the paper)."""
    disturbance: Literal["none", "observer", "integral"] = "observer"
    """Steady force estimate subtracted from A (gcs.control.disturbance): "observer" (on the
    translational dynamics), "integral" (of e_x) or "none" (the paper's law)."""
    disturbance_tau_s: float = 0.5
    """Observer time constant, s."""
    k_i: float = 3.0
    """Integral gain, N/(m s) (needs k_v k_x > m k_i)."""
    disturbance_max_n: float = 3.0
    """Bound on the force estimate |d_hat|, N (anti-windup)."""
    velocity_blend_s: float = 0.1
    """Time constant over which the velocity fed back is made consistent with the position
    estimate (gcs.control.estimate), s; 0: the velocity as the vehicle reports it. On PX4
    SIH 0.5 s took the largest |e_x| after t = 3 s from 0.22-0.32 m to 0.10-0.23 m, and 0.1 s
    to 0.11-0.15 m, with final errors of 0.02-0.13 m instead of up to 0.18 m (docs/results.md)."""


@dataclass(frozen=True)
class VehicleParamsConfig:
    """A mission's ``[vehicle]`` keys: each one's unit, default, bounds and meaning are
    :data:`gcs.vehicle_spec.FACTS` (one definition for the mission, vehicle-sim and the model)."""

    mass_kg: float = float(FACT["mass_kg"].default)
    max_thrust_n: float = float(FACT["max_thrust_n"].default)
    autopilot: Autopilot = DEFAULT_AUTOPILOT
    autopilot_tau_s: float = float(FACT["autopilot_tau_s"].default)
    command_delay_s: float = float(FACT["command_delay_s"].default)
    drag_n_s_per_m: float = float(FACT["drag_n_s_per_m"].default)
    """The path-following law feeds it forward too (gcs.control.path_following)."""
    estimator: Estimator = DEFAULT_ESTIMATOR


@dataclass(frozen=True)
class PathConfig:
    kind: Literal["line", "bezier", "waypoints"]
    points_m: tuple[Vec3, ...]
    """line: (from, to); bezier: control points; waypoints: points passed through; ENU m."""


@dataclass(frozen=True)
class VehicleConfig:
    name: str
    instance: int
    """PX4 SITL instance: sysid instance+1, UDP ports 14540+instance / 14580+instance."""
    path: PathConfig
    initial_position_m: Vec3
    """Where it stands on the ground at the start, ENU m (default: below its path start)."""
    params: VehicleParamsConfig


@dataclass(frozen=True)
class DropoutConfig:
    link: tuple[str, str] | None
    """The undirected link that drops, or None for every link ("*")."""
    start_s: float
    end_s: float
    """Down over [start_s, end_s) in mission time."""
    every_s: float | None = None
    """Repeat period, s (None: once)."""


@dataclass(frozen=True)
class SessionOutageConfig:
    vehicle: str
    start_s: float
    end_s: float
    """The vehicle's zenoh session is closed over [start_s, end_s) and then opened again
    (``gcs run``); ``gcs sim`` drops every gamma message to and from it in that window."""


@dataclass(frozen=True)
class RadioConfig:
    """A range-limited radio: a message over a distance d is received with probability
    Phi(10 eta log10(range_m / d) / shadowing_db) (gcs.network.radio), on top of the
    schedule and the loss."""

    range_m: float
    """Where half the messages get through, m: the radio's own (power, antennas), no default."""
    path_loss_exponent: float = 2.0
    """eta of the log-distance path loss: 2.01 measured for 802.11 between small UAVs over an
    open field (gcs.network.radio)."""
    shadowing_db: float = 4.0
    """sigma of the log-normal shadowing, dB, how gradual the edge of the range is: 2.8-5.3
    measured over suburban and open fields (gcs.network.radio)."""


@dataclass(frozen=True)
class NetworkConfig:
    links: tuple[tuple[str, str], ...]
    """Undirected base graph (every pair when the file names none)."""
    loss_probability: float = 0.0
    """Probability that one gamma message is lost on one link."""
    delay_s: float = 0.0
    """Delivery delay of every gamma message, s."""
    seed: int = 0
    """Seed of the loss draws."""
    dropouts: tuple[DropoutConfig, ...] = ()
    session_outages: tuple[SessionOutageConfig, ...] = ()
    radio: RadioConfig | None = None
    """``model = "range"``: links that depend on distance (gcs.network.radio); None: the
    scripted schedule alone ("scripted")."""


@dataclass(frozen=True)
class DisturbanceConfig:
    vehicle: str
    kind: Literal["wind", "hold"]
    start_s: float
    end_s: float
    force_n: Vec3 = (0.0, 0.0, 0.0)
    """wind: force on the body, ENU newtons."""


@dataclass(frozen=True)
class SecurityConfig:
    signing_key_file: str | None = None
    """File with the 32-byte MAVLink 2 signing key as 64 hex digits (relative to the mission
    file). The key itself is never printed or logged."""
    signing_key_env: str | None = None
    """... or the name of an environment variable holding it."""

    @property
    def signing(self) -> bool:
        return self.signing_key_file is not None or self.signing_key_env is not None


@dataclass(frozen=True)
class RealtimeConfig:
    """What ``gcs run`` asks of the machine (gcs.run.realtime_gate): measured over the hover
    before t = 0, a figure past its limit refuses the coordinated phase (the fleet holds and
    lands, status ``refused``); in flight, a hard limit holds the fleet."""

    window_s: float = 2.0
    """The pre-flight window: the last seconds of the take-off and hover before t = 0, s."""
    max_deadline_miss_fraction: float = 0.05
    """Control periods that started more than one period late, of those in the window: the
    16-ring inside one core passed at 6.5 % and then flew with 8 %, degraded (1.49 m of its
    1.5 m separation); the service frozen 40-90 ms twice a second flies at about 1 %."""
    max_skipped_fraction: float = 0.2
    """Control periods skipped, of those due in the window (a period that starts late overtakes
    the ones before it): the service frozen 40-90 ms twice a second skips about 13 % and flies;
    the whole process frozen 120 ms of every 320 ms skipped 34 % and crawled to its time limit
    (tests/service/test_service_inprocess.py)."""
    max_tick_lateness_p95_ms: float = 90.0
    """95th percentile of how late the control periods started, ms: a command that late is
    what the PX4-like rate loop tolerates (it lost the attitude at 90 ms of command delay)."""
    min_odometry_rate_fraction: float = 0.5
    """Each vehicle's ODOMETRY rate in the window, as a fraction of the rate asked for."""
    max_odometry_age_p95_ms: float = 90.0
    """95th percentile of each vehicle's ODOMETRY age when the control period reads it, ms."""
    max_round_trip_p95_ms: float = 90.0
    """95th percentile of each vehicle's MAVLink round trip (TIMESYNC), ms: the delay from its
    state to a command acting on it. An ODOMETRY that arrives on time but 120 ms old (a radio's
    latency) is fresh by its arrival, and the fleet flew 4 m off its paths; the rate loop loses
    the attitude at 90 ms of command delay (docs/results.md)."""
    hold_tick_lateness_ms: float = 500.0
    """In flight: one control period this late holds the fleet, ms; 0: never."""
    hold_odometry_age_ms: float = 500.0
    """In flight: the median over the live vehicles of their ODOMETRY age past this holds the
    fleet (one vehicle whose telemetry stops is lost, not held: the median; over two vehicles
    at least, so that an agent of one loses its vehicle rather than blame the machine), ms;
    0: never."""
    hold_gamma_silence_s: float = 3.0
    """In flight: a process whose vehicles have neighbours flown elsewhere (an agent, a shard)
    that has heard no gamma from any vehicle flown elsewhere for this long, outside its
    scripted session outages, has lost the zenoh network: it holds its vehicles, then lands
    them, s; 0: never. (One link that drops is the paper's case, flown through; every one at
    once, for seconds, is a network that is gone.)"""


@dataclass(frozen=True)
class Mission:
    file: str
    mission: MissionSection
    coordination: CoordinationConfig
    gains: GainsConfig
    vehicles: tuple[VehicleConfig, ...]
    network: NetworkConfig
    disturbances: tuple[DisturbanceConfig, ...] = field(default=())
    security: SecurityConfig = field(default=SecurityConfig())
    realtime: RealtimeConfig = field(default=RealtimeConfig())

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.vehicles]
