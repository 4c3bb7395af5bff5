"""Time-coordination law (eq 29) on a time-varying graph, batched over vehicles.

    gamma_ddot_i = -b (gamma_dot_i - 1) - a (L gamma)_i - s_alpha alpha_bar_i
    alpha_bar_i  = alpha_1,i . e_x,i + alpha_2,i . e_v,i
    alpha_1 = k_x x_d' + c1 x_d'',   alpha_2 = c1 x_d' + m x_d''

Slips in the paper's text that are settled here: its second alpha row prints e_v,1 where e_v,i
is meant; the underbrace "= -alpha_bar" is garbled, and the sign used (a vehicle behind its path
slows its own gamma) is the one consistent with the Lyapunov function (40). ``s_alpha`` (default
1, the paper) is an added scale on alpha_bar: in the fleet's mean gamma_ddot one vehicle's
alpha_bar is divided by n and fought by b, so a larger scale is offered as a documented option.

Each agent only knows its neighbours' gamma through messages, so (L gamma)_i is formed from its
own estimates gamma_hat_ij (see :func:`laplacian_term`), and links are whatever is up now.

Delay (not in the paper): a consensus mode of natural frequency w = sqrt(a lambda) loses
w tau of phase margin to information of age tau. With ``delay_ref_s`` = tau_ref > 0 each agent
scales its consensus gains by s_i = min(1, tau_ref / tau_i), a -> a s_i^2 and d -> d s_i,
where tau_i is the age of what it knows of its neighbours (:func:`delay_scale`): w tau and
the damping ratio of the consensus modes then stay what they are at tau_ref. Coordination gets
slower, not unstable, as the network gets worse, and returns to full strength when it heals.

Schedule (not in the paper): eq 29 keeps the fleet together but not on the mission clock; a
vehicle held back delays everyone, for good. ``schedule = "on_time"`` replaces the speed
reference 1 of the b term by 1 - sigma(gamma_i - t),

    gamma_ddot_i = -b (gamma_dot_i - 1 + sigma(gamma_i - t)) - ...,
    sigma(e) = c tanh(k_t e / c),

with k_t the schedule gain and c (``catch_up_max``) the largest speed-up it asks for
(:func:`schedule_term`). Every agent has the same clock t, so the term is common to all of
them: the Laplacian's disagreement modes keep the consensus of eq 29, and only the mean
gamma is pulled to t. For that mean, e = gamma - t obeys e'' + b e' + b sigma(e) = 0 away from
the bounds, with the Lyapunov function V = e'^2 / 2 + b int_0^e sigma, V' = -b e'^2 <= 0
(sigma monotone and sector bounded): the fleet returns to the clock without overshoot when
b^2 >= 4 b k_t (k_t <= b / 4, critically damped at k_t = 0.5 with b = 2), at a speed of at
most 1 + c, and the bounds on gamma_dot and gamma_ddot still apply on top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.control.paths import PathDerivatives
from gcs.control.so3 import AnyArray, Array, clip

__all__ = [
    "TCParams",
    "laplacian",
    "laplacian_term",
    "alpha_vectors",
    "alpha_bar",
    "alpha_bar_rate",
    "gamma_ddot",
    "bound_gamma_ddot",
    "bounded_gamma_dddot",
    "integrate_gamma",
    "filter_alpha",
    "schedule_term",
    "delay_scale",
    "information_age",
]


@dataclass(frozen=True)
class TCParams:
    """Gains of eq 29 and the documented remedies around it."""

    a: float | Array = 1.0
    """Consensus gain on (L gamma)_i, 1/s^2. a, b, d and alpha_scale may be per vehicle, (N,):
    runs of a sweep that vary them fly in one batch (:func:`gcs.fleet.plan.stack_plans`)."""
    b: float | Array = 2.0
    """Damping of z = gamma_dot - 1, 1/s."""
    d: float | Array = 0.0
    """Consensus damping on (L gamma_dot)_i, 1/s (0: the paper's law)."""
    c1: float = 0.5
    """Cross-term constant of the Lyapunov function (40), used in alpha_1, alpha_2."""
    alpha_scale: float | Array = 1.0
    """s_alpha: scale on alpha_bar (1 is the paper's law)."""
    gamma_dot_min: float = -np.inf
    """Lower bound on gamma_dot (the paper has none; gamma_dot < 0 runs the path backwards)."""
    gamma_dot_max: float = np.inf
    """Upper bound on gamma_dot."""
    gamma_ddot_max: float = np.inf
    """Bound on |gamma_ddot|, 1/s (the paper has none). A vehicle rejoining a graph whose
    gamma ran ahead of its own otherwise catches up at once, and the reference acceleration
    x_d' gamma_ddot asks for more thrust than it has. Approached smoothly from half of it
    (:func:`bound_gamma_ddot`)."""
    gamma_dot_band: float = 0.25
    """Width of the band inside each bound on gamma_dot over which gamma_ddot towards the
    bound fades out (:func:`bound_gamma_ddot`)."""
    alpha_filter_s: float = 0.0
    """Time constant of a first-order low-pass on alpha_bar, s (0: none, the paper's law)."""
    delay_ref_s: float = 0.0
    """tau_ref of the delay scaling of a and d, s (0: none, the paper's law)."""
    schedule_gain: float = 0.0
    """k_t of the on-time schedule term, 1/s (0: relative, the paper's law)."""
    catch_up_max: float = 1.0
    """c: the on-time term asks for gamma_dot at most 1 + c (and at least 1 - c)."""


def laplacian(adjacency: AnyArray) -> Array:
    """L = D - Adj of an undirected graph given as a symmetric boolean/0-1 matrix."""
    adj = np.asarray(adjacency, dtype=float)
    adj = adj * (1.0 - np.eye(adj.shape[0]))
    return np.diag(np.add.reduce(adj, axis=1)) - adj


def laplacian_term(gamma: Array, gamma_hat: Array, linked: AnyArray) -> Array:
    """(L gamma)_i = sum_j linked_ij (gamma_i - gamma_hat_ij), from agent i's own view.

    ``gamma_hat[i, j]`` is agent i's latest estimate of gamma_j; ``linked[i, j]`` says whether
    that information is usable now (link up and fresh). With perfect information this is L gamma.
    For a shard of a fleet the arrays are (hosted agents x all vehicles); the caller keeps an
    agent's own column unlinked.
    """
    w = np.asarray(linked, dtype=float)
    if w.shape[0] == w.shape[1]:
        np.fill_diagonal(w, 0.0)
    known = np.where(w > 0, gamma_hat, 0.0)
    return np.add.reduce(w, axis=1) * gamma - np.add.reduce(w * known, axis=1)


def alpha_vectors(ref: PathDerivatives, k_x: Array, mass: Array, c1: float) -> tuple[Array, Array]:
    """alpha_1,i and alpha_2,i of eq 29, each (N, 3)."""
    a1 = k_x[:, None] * ref.x_d1 + c1 * ref.x_d2
    a2 = c1 * ref.x_d1 + mass[:, None] * ref.x_d2
    return a1, a2


def alpha_bar(
    ref: PathDerivatives, e_x: Array, e_v: Array, k_x: Array, mass: Array, c1: float
) -> Array:
    """alpha_bar_i = alpha_1,i . e_x,i + alpha_2,i . e_v,i; shape (N,)."""
    a1, a2 = alpha_vectors(ref, k_x, mass, c1)
    return np.einsum("ni,ni->n", a1, e_x) + np.einsum("ni,ni->n", a2, e_v)


def alpha_bar_rate(
    ref: PathDerivatives,
    gamma_dot: Array,
    e_x: Array,
    e_v: Array,
    e_x_dot: Array,
    e_v_dot: Array,
    k_x: Array,
    mass: Array,
    c1: float,
) -> Array:
    """d alpha_bar / dt, with d alpha / dt = alpha(gamma)' gamma_dot."""
    a1, a2 = alpha_vectors(ref, k_x, mass, c1)
    gd = gamma_dot[:, None]
    a1_dot = (k_x[:, None] * ref.x_d2 + c1 * ref.x_d3) * gd
    a2_dot = (c1 * ref.x_d2 + mass[:, None] * ref.x_d3) * gd
    return (
        np.einsum("ni,ni->n", a1_dot, e_x)
        + np.einsum("ni,ni->n", a1, e_x_dot)
        + np.einsum("ni,ni->n", a2_dot, e_v)
        + np.einsum("ni,ni->n", a2, e_v_dot)
    )


def schedule_term(schedule_error: Array | None, p: TCParams) -> tuple[Array | float, Array | float]:
    """sigma(e) = c tanh(k_t e / c) of the on-time schedule and sigma'(e), for e = gamma - t;
    (0, 0) when the schedule is relative (k_t = 0 or no error given)."""
    if schedule_error is None or p.schedule_gain <= 0.0 or p.catch_up_max <= 0.0:
        return 0.0, 0.0
    c = p.catch_up_max
    th = np.tanh(p.schedule_gain * schedule_error / c)
    return c * th, p.schedule_gain * (1.0 - th**2)


def gamma_ddot(
    gamma_dot: Array,
    L_gamma: Array,
    L_gamma_dot: Array,
    a_bar: Array,
    p: TCParams,
    scale: Array | float = 1.0,
    schedule_error: Array | None = None,
) -> Array:
    """Eq 29, gamma_ddot = -b z - a (L gamma) - s_alpha alpha_bar with z = gamma_dot - 1, plus
    the optional consensus damping -d (L gamma_dot); ``scale`` is s_i of :func:`delay_scale`
    (a s_i^2, d s_i). With the on-time schedule, z = gamma_dot - 1 + sigma(gamma - t)
    (:func:`schedule_term`; ``schedule_error`` = gamma - t).

    Per eigenvalue lambda of L the consensus modes obey s^2 + (b + d lambda) s + a lambda = 0:
    with d = 0 a strong consensus (large a) is poorly damped unless b is large too, and a large
    b both fights alpha_bar and leaves a gap b / a between a stopped vehicle and the others.
    """
    sigma, _ = schedule_term(schedule_error, p)
    return (
        -p.b * (gamma_dot - 1.0 + sigma)
        - p.a * scale**2 * L_gamma
        - p.d * scale * L_gamma_dot
        - p.alpha_scale * a_bar
    )


def information_age(age: Array, linked: AnyArray) -> Array:
    """tau_i: mean age of agent i's estimates of its linked neighbours, s (0 if none)."""
    w = np.asarray(linked, dtype=float)
    n = np.add.reduce(w, axis=1)
    return np.where(n > 0, np.add.reduce(w * age, axis=1) / np.maximum(n, 1.0), 0.0)


def delay_scale(tau: Array, p: TCParams) -> Array:
    """s_i = min(1, tau_ref / tau_i): the factor on the consensus gains (1 without scaling)."""
    if p.delay_ref_s <= 0.0:
        return np.ones_like(tau)
    return np.minimum(1.0, p.delay_ref_s / np.maximum(tau, 1e-9))


def _soft_clip(g: Array, g_max: float) -> tuple[Array, Array]:
    """phi(g): g itself up to g_max / 2, then a tanh bend that tends to +-g_max; and phi'(g).

    C1 (phi' is continuous), so a gamma_ddot that enters or leaves the bound keeps a
    continuous gamma_dddot and the chain-rule jerk feedforward (eq 28's omega_D) has no step.
    """
    if not np.isfinite(g_max):
        return g, np.ones_like(g)
    g0 = 0.5 * g_max
    over = np.maximum(np.abs(g) - g0, 0.0) / g0
    if not np.count_nonzero(over):  # the usual case: every g within g_max / 2
        return g, np.ones_like(g)
    th = np.tanh(over)
    bent = np.sign(g) * (g0 + g0 * th)
    slope = np.where(over > 0.0, 1.0 - th**2, 1.0)
    return np.where(over > 0.0, bent, g), slope


def _fade(u: Array) -> tuple[Array, Array]:
    """h(u) = 1 - (1 - u)^2 on [0, 1], 0 below, 1 above; and h'(u). C1 at u = 1."""
    c = clip(u, 0.0, 1.0)
    return 1.0 - (1.0 - c) ** 2, np.where((u > 0.0) & (u < 1.0), 2.0 * (1.0 - c), 0.0)


def bound_gamma_ddot(gamma_dot: Array, g_raw: Array, p: TCParams) -> tuple[Array, Array, Array]:
    """gamma_ddot = S(g, gamma_dot) from the raw eq 29 value g, smoothly bounded; and the
    partials dS/dg, dS/dgamma_dot, so that gamma_dddot = dS/dg g_dot + dS/dgamma_dot gamma_ddot
    (:func:`bounded_gamma_dddot`).

    |gamma_ddot| is bent towards gamma_ddot_max (:func:`_soft_clip`), and within
    ``gamma_dot_band`` of a bound on gamma_dot the part of gamma_ddot that pushes towards the
    bound fades to zero (:func:`_fade`), so gamma_dot approaches its bound without reaching it
    in a corner. A hard clip would switch gamma_dddot, and with it the commanded body rates,
    by a step each time a bound engages or lets go (a rejoining vehicle's catch-up does both).
    """
    g1, dg1 = _soft_clip(g_raw, p.gamma_ddot_max)
    band = p.gamma_dot_band
    h_lo, dh_lo = _fade((gamma_dot - p.gamma_dot_min) / band)
    h_hi, dh_hi = _fade((p.gamma_dot_max - gamma_dot) / band)
    toward_low = g1 < 0.0
    h = np.where(toward_low, h_lo, h_hi)
    dh_dgd = np.where(toward_low, dh_lo / band, -dh_hi / band)
    return g1 * h, dg1 * h, g1 * dh_dgd


def bounded_gamma_dddot(g_dddot_raw: Array, g_ddot: Array, dS_dg: Array, dS_dgd: Array) -> Array:
    """d/dt of the bounded gamma_ddot S(g, gamma_dot) of :func:`bound_gamma_ddot`."""
    return dS_dg * g_dddot_raw + dS_dgd * g_ddot


def filter_alpha(alpha_f: Array, a_bar: Array, dt: float, tau_s: float) -> Array:
    """One exact step of d alpha_f / dt = (alpha_bar - alpha_f) / tau over dt."""
    if tau_s <= 0.0:
        return a_bar
    return alpha_f + (1.0 - np.exp(-dt / tau_s)) * (a_bar - alpha_f)


def integrate_gamma(
    gamma: Array, gamma_dot: Array, g_ddot: Array, dt: float, p: TCParams
) -> tuple[Array, Array]:
    """Advance (gamma, gamma_dot) over dt with constant gamma_ddot; gamma_dot kept in bounds."""
    new_gd = clip(gamma_dot + g_ddot * dt, p.gamma_dot_min, p.gamma_dot_max)
    new_g = gamma + 0.5 * (gamma_dot + new_gd) * dt
    return new_g, new_gd
