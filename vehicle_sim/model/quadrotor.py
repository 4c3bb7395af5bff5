"""N rigid-body quadrotors with their autopilot inner loops (eq 1 of the paper, in NED/FRD).

State per vehicle (one column of a (17, N) array, integrated by one forward-Euler step as
PX4's SIH does (vehicle-sim at SIH's 250 Hz, gcs sim at 500 Hz) or by RK4 (the benchmarks'
yardstick), commands held over a step; one row per component keeps every numpy operation on
a contiguous vector of N):

    pos_ned (3) | vel_ned (3) | q = (w, x, y, z), body FRD -> NED (4) | omega_frd (3) | act (4)

    # m dv/dt = m g e3_ned - f R e3_frd - c v + F_ext  (thrust along -z of FRD, linear drag c)
    # dq/dt   = 1/2 q * (0, omega)
    # J domega/dt = tau - k_w omega - omega x J omega (rate_loop only; k_w: SIH_KDW)

Inner loops (the paper's autopilot, Section II-B), chosen per vehicle:

* ``ideal``: omega = omega_c and f = f_c at once (``act[0]`` holds f).
* ``first_order``: domega/dt = (omega_c - omega)/tau and df/dt = (f_c - f)/tau (``act[0]`` is f).
* ``rate_loop``: PX4 v1.16 flying its SIH quadrotor. PX4's rate controller and control
  allocator (vehicle_sim.model.rate_loop) turn the commanded rates and the collective thrust
  into motor commands u_i in [0, 1]; each motor lags u_i by SIH_T_TAU, and
  SIH's model makes moments of them: roll L_ROLL T_MAX (-u1 + u2 + u3 - u4), pitch L_PITCH
  T_MAX (u1 - u2 + u3 - u4), yaw Q_MAX (u1 + u2 - u3 - u4), with the damping -SIH_KDW omega
  (``act`` holds the four rotor thrusts T_MAX u_i, N). With PX4's gains this makes yaw the
  slow axis: ~0.1 s of dead time, then a time constant of ~0.45 s, as measured on PX4 SIH.

Commands pass through an optional pure delay. Normalized thrust u maps to f_c = u f_max.
Ground contact: the vehicle cannot sink below z = 0; it stays landed (at rest, level) until its
thrust exceeds its weight. The measured tracking bounds delta_p, delta_q, delta_r, delta_f
(eqs 15-18) are accumulated while airborne.
"""

from __future__ import annotations

from collections import deque
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from vehicle_sim.model.disturbances import DisturbanceWindow, external_forces, held
from vehicle_sim.model.estimator import EstimatorModel
from vehicle_sim.model.params import AUTOPILOTS, GRAVITY, QuadParams
from vehicle_sim.model.rate_loop import RateLoop, sih_allocation
from vehicle_sim.model.rotation import body_z, cross_rows, quat_rate
from vehicle_sim.model.tracking import TrackingBounds, TrackingRecord

Array = NDArray[np.float64]

__all__ = ["QuadrotorFleet", "STATE_SIZE"]

STATE_SIZE = 17
POS, VEL, QUAT, OMEGA, ACT = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 17)
IDEAL, FIRST_ORDER, RATE_LOOP = (AUTOPILOTS.index(k) for k in AUTOPILOTS)
Integrator = Literal["rk4", "euler"]
INTEGRATORS: tuple[str, ...] = ("rk4", "euler")
REST_EPS = 1e-9
"""Below this (m/s, rad/s, N, normalized torque) a grounded, disarmed vehicle is at rest."""


class QuadrotorFleet:
    """N simulated quadrotors stepped together. I/O-free: time is passed in.

    Public arrays are (N, 3) views in NED / FRD; commands are body rates (rad/s, FRD) and
    normalized thrust (0..1).
    """

    def __init__(
        self,
        params: list[QuadParams],
        pos_ned: Array,
        yaw_ned_rad: Array,
        disturbances: list[DisturbanceWindow] | None = None,
        seeds: list[int] | None = None,
        integrator: Integrator = "euler",
    ) -> None:
        n = len(params)
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator: one of {', '.join(INTEGRATORS)} (got {integrator!r})")
        self.integrator = integrator
        """``euler``: one forward-Euler step, as PX4's SIH integrates (vehicle-sim, gcs sim);
        ``rk4``: four derivatives a step (within 0.4 mm over a 3 s manoeuvre at 500 Hz)."""
        self.n = n
        self.params = list(params)
        self.kind = np.array([AUTOPILOTS.index(p.autopilot) for p in params])
        self.mass = np.array([p.mass_kg for p in params])
        self.f_max = np.array([p.max_thrust_n for p in params])
        self.delay = np.array([p.command_delay_s for p in params])
        self._inv_mass = 1.0 / self.mass
        self._drag_over_m = np.array([p.drag_n_s_per_m for p in params]) * self._inv_mass
        self._Jt = np.array([p.inertia_kg_m2 for p in params]).T  # (3, N)
        self._inv_tau_motor = 1.0 / np.array([p.motor_tau_s for p in params])
        self._inv_tau_ap = 1.0 / np.array([p.autopilot_tau_s for p in params])
        self._k_w = np.array([p.angular_damping_n_m_s for p in params])
        alloc = np.stack([sih_allocation(p) for p in params])  # (N, 4, 4)
        self._alloc_t = np.ascontiguousarray(alloc[:, 1:, :].transpose(1, 2, 0))  # (3, 4, N)
        self._mix_t = np.ascontiguousarray(np.linalg.inv(alloc)[:, :, 1:].transpose(1, 2, 0))
        self._is_rate = self.kind == RATE_LOOP
        self._is_first = self.kind == FIRST_ORDER
        self._is_ideal = self.kind == IDEAL
        self._any_rate = bool(self._is_rate.any())
        self._all_rate = bool(self._is_rate.all())
        self._any_first = bool(self._is_first.any())
        self._any_ideal = bool(self._is_ideal.any())
        self.disturbances = list(disturbances or [])
        self.disturbance_t0 = 0.0
        """Time (in the step clock) at which the disturbance windows' t = 0 falls."""
        self._s = np.zeros((STATE_SIZE, n))
        self._s[POS] = np.asarray(pos_ned, dtype=float).T
        half = 0.5 * np.asarray(yaw_ned_rad, dtype=float)
        self._s[6] = np.cos(half)
        self._s[9] = np.sin(half)
        self.landed = self._s[2] >= -1e-6
        self._s[2, self.landed] = 0.0
        self.armed = np.zeros(n, dtype=bool)
        # commands as last received (before the delay) and as applied by the inner loop
        self._cmd_rates = np.zeros((3, n))
        self._cmd_thrust = np.zeros(n)
        self._applied_rates = np.zeros((3, n))
        self._applied_thrust = np.zeros(n)
        self._pending: deque[tuple[float, NDArray[np.bool_], Array, Array]] = deque()
        self._omega_prev = np.zeros((3, n))
        self.rate_loop = RateLoop(self.params)
        """PX4's rate controllers and allocator (the rate_loop vehicles' inner loop)."""
        self._hold_pos: dict[int, Array] = {}
        self._ext_acc = np.zeros((3, n))
        self._ext_up_n = np.zeros(n)
        self._tracking = TrackingRecord(n)
        self.estimator = EstimatorModel(self.params, list(range(n)) if seeds is None else seeds)
        """What each autopilot's estimator reports (``est_pos_ned``, ``est_vel_ned``)."""

    # ----------------------------------------------------------------- inputs
    def set_armed(self, armed: NDArray[np.bool_] | bool) -> None:
        """Arm or disarm; a disarmed vehicle's rotors get no command."""
        self.armed = np.logical_or(np.zeros(self.n, dtype=bool), armed)  # a new (N,) array

    def command(
        self, t: float, rates_frd: Array, thrust_norm: Array, mask: NDArray[np.bool_] | None = None
    ) -> None:
        """Body rates (N, 3; rad/s, FRD) and normalized thrust (N,; 0..1) received at time t."""
        m = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        rates = np.asarray(rates_frd, dtype=float).T
        thrust = np.clip(np.asarray(thrust_norm, dtype=float), 0.0, 1.0)
        self._cmd_rates = np.where(m, rates, self._cmd_rates)
        self._cmd_thrust = np.where(m, thrust, self._cmd_thrust)
        now = m & (self.delay <= 0.0)
        self._applied_rates[:, now] = self._cmd_rates[:, now]
        self._applied_thrust[now] = self._cmd_thrust[now]
        later = m & ~now
        if later.any():
            self._pending.append((t, later, self._cmd_rates.copy(), self._cmd_thrust.copy()))

    def command_row(self, t: float, row: int, rates_frd: Array, thrust_norm: float) -> None:
        """One vehicle's body rates (3,; rad/s, FRD) and normalized thrust received at time t:
        :meth:`command` with a mask of that row alone, without building arrays of N."""
        self._cmd_rates[:, row] = rates_frd
        self._cmd_thrust[row] = min(max(float(thrust_norm), 0.0), 1.0)
        if self.delay[row] <= 0.0:
            self._applied_rates[:, row] = self._cmd_rates[:, row]
            self._applied_thrust[row] = self._cmd_thrust[row]
        else:
            later = np.zeros(self.n, dtype=bool)
            later[row] = True
            self._pending.append((t, later, self._cmd_rates.copy(), self._cmd_thrust.copy()))

    def _release_delayed(self, t: float) -> None:
        """Apply every command whose vehicle's delay has passed, oldest first (so the newest
        due one wins). Each vehicle waits its own delay: a vehicle with a short one is not held
        behind the entries of one with a longer one (the line is a few entries long)."""
        for t_cmd, mask, rates, thrust in self._pending:
            due = mask & (t_cmd + self.delay <= t + 1e-12)
            if due.any():
                self._applied_rates[:, due] = rates[:, due]
                self._applied_thrust[due] = thrust[due]
                mask &= ~due
        while self._pending and not self._pending[0][1].any():
            self._pending.popleft()

    # ---------------------------------------------------------------- outputs
    @property
    def pos_ned(self) -> Array:
        """Position, m, local NED; (N, 3)."""
        return self._s[POS].T

    @property
    def vel_ned(self) -> Array:
        """Velocity, m/s, local NED; (N, 3)."""
        return self._s[VEL].T

    @property
    def est_pos_ned(self) -> Array:
        """Position as the autopilot's estimator reports it, m, local NED; (N, 3)."""
        return self.estimator.position(self.pos_ned)

    @property
    def est_vel_ned(self) -> Array:
        """Velocity as the autopilot's estimator reports it, m/s, local NED; (N, 3)."""
        return self.estimator.velocity(self.vel_ned)

    @property
    def quat_ned_frd(self) -> Array:
        """Attitude (w, x, y, z), body FRD to NED; (N, 4)."""
        return self._s[QUAT].T

    @property
    def rates_frd(self) -> Array:
        """Body rates, rad/s, FRD; (N, 3)."""
        return self._s[OMEGA].T

    @property
    def cmd_rates_frd(self) -> Array:
        """Last body-rate command received (before any delay); (N, 3)."""
        return self._cmd_rates.T

    @property
    def cmd_thrust(self) -> Array:
        """Last normalized thrust command received; (N,)."""
        return self._cmd_thrust

    def thrust_n(self) -> Array:
        """Total thrust produced now, N; (N,)."""
        return self._thrust_of(self._s[ACT])

    def _thrust_of(self, act: Array) -> Array:
        """The total thrust (N,) held by the ``act`` rows of a state, N: the four rotors' sum
        for a rate_loop vehicle, act[0] for the others (with no np.where where all are alike:
        this runs at every derivative)."""
        if self._all_rate:
            return np.add.reduce(act, axis=0)
        if self._any_rate:
            return np.where(self._is_rate, np.add.reduce(act, axis=0), act[0])
        return act[0]

    def accel_ned(self) -> Array:
        """dv/dt now, m/s^2, NED; (N, 3)."""
        rates_c, f_c = self._targets()
        return self._derivative(self._s, rates_c, f_c, self._s[ACT])[VEL].T

    def tracking_bounds(self, rows: range | None = None) -> list[TrackingBounds]:
        """Measured delta_p, delta_q, delta_r (rad/s) and delta_f (N) of eqs 15-18, per vehicle
        (of ``rows``: all by default)."""
        return self._tracking.bounds(range(self.n) if rows is None else rows)

    # ----------------------------------------------------------------- stepping
    def _targets(self) -> tuple[Array, Array]:
        """Rates (3, N; rad/s, FRD) and total thrust (N,; newtons) the inner loop acts on."""
        rates = self._applied_rates * self.armed
        f_c = self._applied_thrust * self.armed * self.f_max
        return rates, f_c

    def _derivative(self, s: Array, rates_c: Array, f_c: Array, rotors_c: Array) -> Array:
        """ds/dt for the state laid out as (STATE_SIZE, N) (one row per component)."""
        d = np.empty_like(s)
        q = s[6:10]
        omega = s[10:13]
        act = s[13:17]
        f = self._thrust_of(act)
        d[0:3] = s[3:6]
        # m dv/dt = m g e3 - f R e3_frd + F_ext; R e3 is quadratic in q
        zb = body_z(q)
        d[3:6] = self._ext_acc - (f * self._inv_mass) * zb - self._drag_over_m * s[3:6]
        d[5] += GRAVITY
        # dq/dt = 1/2 q * (0, omega), bilinear in q and omega
        d[6:10] = quat_rate(q, omega)
        # inner loops
        if self._any_rate:
            tau = np.add.reduce(self._alloc_t * act[None], axis=1) - self._k_w * omega
            gyro = cross_rows(omega, self._Jt * omega)
            omega_dot = (tau - gyro) / self._Jt
            act_dot = (rotors_c - act) * self._inv_tau_motor
            if self._all_rate:
                d[10:13] = omega_dot
                d[13:17] = act_dot
            else:
                d[10:13] = np.where(self._is_rate, omega_dot, 0.0)
                d[13:17] = np.where(self._is_rate, act_dot, 0.0)
        else:
            d[10:17] = 0.0
        if self._any_first:
            fo = self._is_first
            d[10:13] = np.where(fo, (rates_c - omega) * self._inv_tau_ap, d[10:13])
            d[13] = np.where(fo, (f_c - act[0]) * self._inv_tau_ap, d[13])
        return d

    def at_rest(self, t: float) -> bool:
        """Every vehicle disarmed on the ground, its motors, rate filters and integrals run
        down to nothing, no command waiting and no disturbance acting at time t: a step would
        leave the rigid bodies and inner loops as they are, and only the estimate wanders."""
        if self.armed.any() or not self.landed.all() or self._pending:
            return False
        if self.disturbances:
            td = t - self.disturbance_t0
            if any(w.active(td) for w in self.disturbances):
                return False
        s = self._s
        residual = max(
            float(np.abs(s[VEL]).max()),
            float(np.abs(s[OMEGA.start :]).max()),  # body rates and motor thrusts
            self.rate_loop.residual(),
        )
        return residual < REST_EPS

    def rest(self, dt: float) -> None:
        """Advance a fleet :meth:`at_rest` by dt: the state stays, the estimate moves on."""
        self.estimator.step(dt)

    def step(self, t: float, dt: float, estimate: bool = True) -> None:
        """Advance the fleet from time t to t + dt (RK4 or Euler, commands held over the step).

        ``estimate``: step the estimator model too (a caller that publishes the estimate at a
        lower rate, as EKF2 does at 100 Hz, steps ``estimator`` itself at that rate)."""
        if self._pending:
            self._release_delayed(t)
        pinned = None
        if self.disturbances:
            td = t - self.disturbance_t0
            ext = external_forces(self.disturbances, self.n, td).T
            self._ext_acc = ext * self._inv_mass
            self._ext_up_n = -ext[2]
            pinned = held(self.disturbances, self.n, td)
        rates_c, f_c = self._targets()
        s0 = self._s
        rotors_c = self._rotor_targets(rates_c, f_c, s0[OMEGA], dt) if self._any_rate else s0[ACT]
        if self._any_ideal:
            ideal = self._is_ideal
            s0[OMEGA] = np.where(ideal, rates_c, s0[OMEGA])
            s0[13] = np.where(ideal, f_c, s0[13])
        k1 = self._derivative(s0, rates_c, f_c, rotors_c)
        if self.integrator == "euler":
            s_new = s0 + dt * k1
        else:
            h = 0.5 * dt
            k2 = self._derivative(s0 + h * k1, rates_c, f_c, rotors_c)
            k3 = self._derivative(s0 + h * k2, rates_c, f_c, rotors_c)
            k4 = self._derivative(s0 + dt * k3, rates_c, f_c, rotors_c)
            s_new = s0 + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        s_new[QUAT] /= np.sqrt(np.add.reduce(s_new[QUAT] ** 2, axis=0))
        self._omega_prev = s0[OMEGA]
        self._ground_contact(s0, s_new)
        if pinned is not None and pinned.any():
            self._pin(s_new, pinned)
        elif self._hold_pos:
            self._hold_pos.clear()
        self._s = s_new
        if estimate:
            self.estimator.step(dt)
        self._record_tracking()

    def _rotor_targets(self, rates_c: Array, f_c: Array, omega: Array, dt: float) -> Array:
        """The rate_loop vehicles' rotor thrust targets (4, N) from PX4's rate controller and
        allocator (vehicle_sim.model.rate_loop), zero for the others, N."""
        rotors = self.rate_loop.rotor_thrusts(rates_c, f_c / self.f_max, omega, ~self.landed, dt)
        return np.where(self._is_rate, rotors, 0.0)

    def _ground_contact(self, s0: Array, s: Array) -> None:
        """z = 0 is solid: touch down at rest, stay landed until thrust exceeds the weight."""
        if not np.count_nonzero(self.landed) and s[2].max() < 0.0:
            return  # all in the air (NED: z < 0), as they were: nothing touches down
        f = self._thrust_of(s[ACT])
        q = s[QUAT]
        up = f * (1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)) + self._ext_up_n  # upward force, N
        lifts = up > self.mass * GRAVITY
        rest = (self.landed & ~lifts) | (~self.landed & (s[2] >= 0.0))
        if rest.any():
            s[2, rest] = 0.0
            s[VEL.start : VEL.stop, rest] = 0.0
            s[OMEGA.start : OMEGA.stop, rest] = 0.0
            qr = q[:, rest]
            yaw = np.arctan2(
                2.0 * (qr[0] * qr[3] + qr[1] * qr[2]), 1.0 - 2.0 * (qr[2] ** 2 + qr[3] ** 2)
            )
            s[6, rest] = np.cos(0.5 * yaw)
            s[7, rest] = 0.0
            s[8, rest] = 0.0
            s[9, rest] = np.sin(0.5 * yaw)
            s[0:2, rest] = s0[0:2, rest]
            self.rate_loop.integral[:, rest] = 0.0
        self.landed = rest

    def _pin(self, s: Array, pinned: NDArray[np.bool_]) -> None:
        """Hold disturbance: pinned vehicles keep the position they had when the hold began."""
        for i in (int(k) for k in np.flatnonzero(pinned)):
            if i not in self._hold_pos:
                self._hold_pos[i] = s[POS, i].copy()
            s[POS, i] = self._hold_pos[i]
            s[VEL, i] = 0.0
        for i in [k for k in self._hold_pos if not pinned[k]]:
            del self._hold_pos[i]

    def _record_tracking(self) -> None:
        flying = self.armed & ~self.landed
        n_flying = int(np.count_nonzero(flying))  # (ndarray.any and .all cost 3-4 us each here)
        if not n_flying:
            return
        err = np.empty((4, self.n))
        err[:3] = np.abs(self._cmd_rates - self._s[OMEGA])
        err[3] = np.abs(self._cmd_thrust * self.f_max - self.thrust_n())
        self._tracking.add(flying, n_flying, err)
