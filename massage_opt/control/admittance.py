"""The paper's discrete adaptive admittance (eq. 1–3) along the surface normal, position form.

The controller turns the contact-force error into an offset ``x_c`` [m] of the tool along
the *pressing direction* (into the body, i.e. minus the outward surface normal), added on
top of the planned trajectory. It never sees the tissue's stiffness: it only reads the
measured force ``f_e`` and the desired force ``f_d``.

Sign convention and why it converges
------------------------------------
Conventions (docs/architecture.md#conventions): ``f_e >= 0`` is the compressive contact
force [N] along the normal; ``x_c`` [m] is the commanded offset along the pressing
direction, so a larger ``x_c`` pushes deeper and the tissue answers with a larger
``f_e``: locally ``f_e = f_0 + K x_c`` with an unknown tangent stiffness ``K > 0`` [N/m].

Paper eq. 1 with the environment stiffness term dropped (Duan et al. 2018; see
docs/facts.md#adaptive-admittance)::

    m x_c'' + b (x_c' + phi) = f_d - f_e                                   (1)
    phi(t) = phi(t - T) + sigma (f_e(t - T) - f_d(t - T)) / b              (2)

``phi`` [m/s] is a velocity bias; in continuous time (2) reads
``phi' = sigma (f_e - f_d) / (b T)``. Differentiate (1) once and substitute
``f_e' = K x_c'`` and (2)::

    m x_c''' + b x_c'' + K x_c' + (sigma K / (T)) (x_c - x_*) = 0

with ``x_*`` the offset at which ``f_e = f_d``. Its characteristic polynomial
``m s^3 + b s^2 + K s + sigma K / T`` is Hurwitz (Routh: every coefficient > 0 and
``b K > m sigma K / T``) exactly when::

    sigma > 0   and   b > m sigma / T.

Both conditions are independent of ``K``: the force converges to ``f_d`` on any tissue
stiffness, which is the point of the adaptive term. With the *other* sign
(``phi += sigma (f_d - f_e) / b``, i.e. ``sigma < 0`` above) the constant coefficient is
negative and the loop diverges for every ``K`` (tests/test_admittance.py checks both).
Reading the sign physically: the force is too low (``f_e < f_d``) -> ``phi`` decreases ->
``-b phi`` in (1) grows -> the tool is driven deeper -> ``f_e`` rises. Flipping the
direction of ``x_c`` (outward normal) flips the sign of ``K``, and then ``phi`` must be
updated with ``f_d - f_e``: the "b - Δb" that public reproductions needed.

Discretization (paper eq. 3) at the control period ``T``; ``x_e`` is the planned motion
along the normal, so the state kept here is the offset ``u = x_c - x_e``::

    u''(t) = [Δf(t) - b u'(t-1) - b phi(t)] / m,     Δf = f_d - f_e
    u'(t)  = u'(t-1) + u''(t) T
    u(t)   = u(t-1) + u'(t) T

Eq. 3 as printed subtracts ``phi`` without the factor ``b``; that is dimensionally a
force only if ``phi`` is, which contradicts eq. 1–2 (``phi`` is a velocity there). We keep
eq. 1's ``b phi`` so the discrete law is the discretization of eq. 1 it claims to be.

The velocity update is explicit, ``u'(t) = u'(t-1) (1 - b T / m) + ...``: it needs
``b T / m < 2`` to be stable and ``< 1`` not to ring at the Nyquist rate (a large damping
with a small mass alternates sign each period); the constructor rejects ``b T >= 2 m``.

The Routh argument above (and the paper's, Duan et al. 2018) is continuous-time and holds
for every K. The discrete loop does not: with the contact as a spring ``f_e = K u`` read
``delay`` periods after the command, the explicit update goes unstable above a largest
stiffness, :func:`stability_margin` (the spectral radius of the closed loop's one-period
map, bisected over K). With the defaults: 303 N/mm for a one-period delay, 99 N/mm for
two, 59 N/mm for three (24 ms, about the simulated loop's sensor hold, period and servo
lag), against tangent stiffnesses of at most about 15 N/mm for a back.

Practical guards that the paper does not list (each documented where it acts): the
offset and its rate are clamped (``max_offset``, ``max_speed``), and ``phi`` stops
integrating while a clamp is active (anti-windup), so a lost contact does not wind the
controller up into a hard strike when the body comes back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from massage_opt._validate import positive
from massage_opt.errors import InvalidInput
from massage_opt.units import SERVO_PERIOD

# Defaults tuned in the PyBullet world (palm on the lumbar tissue, 15–70 N, tissue 0.5–2x
# the default back) and checked on the pure-numpy plant of tests/test_admittance.py.
# * b: the loop's delays (100 Hz sensor hold, one 8 ms period, servo lag: about 20–25 ms)
#   bound the crossover K / b; b = 800 N*s/m keeps it under 15 rad/s up to K = 12 N/mm
#   (2x tissue at 80 N); b = 300 rings at 70 N on 2x tissue.
# * sigma: the adaptive term adds a slow complex pole pair with omega^2 ~ sigma K / (T b)
#   and damping ratio zeta ~ sqrt(K T / (4 sigma b)); soft tissue (small K) makes it the
#   least damped, and with the loop's delays sigma = 0.1 already oscillates in PyBullet
#   (press: +-25 N limit cycle at 1.3 Hz). sigma = 0.02 gives zeta ~ 0.5 at K = 2 N/mm.
# * m = 8 kg: the explicit update of the damper, v <- v (1 - b T / m) + ..., rings at the
#   Nyquist rate when b T / m > 1 and diverges above 2 (checked at construction); b T / m =
#   0.8 here. It also keeps the payload's inertia (1.9 kg below the sensor, seen by the
#   wrist sensor) from making the effective virtual mass small.
# The Routh condition b > m sigma / T = 20 N*s/m holds 40x over.
DEFAULT_MASS = 8.0
DEFAULT_DAMPING = 800.0
DEFAULT_SIGMA = 0.02
DEFAULT_PERIOD = SERVO_PERIOD


@dataclass
class AdmittanceState:
    """Snapshot of the controller after a step.

    Attributes:
        offset: Commanded offset x_c along the pressing direction [m].
        velocity: Its rate [m/s].
        acceleration: Its second derivative [m/s^2].
        phi: Adaptive velocity bias phi [m/s].
        force_error: f_d - f_e of this step [N].
        saturated: Whether a clamp (offset or speed) was active this step.
    """

    offset: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0
    phi: float = 0.0
    force_error: float = 0.0
    saturated: bool = False


class AdaptiveAdmittance:
    """Discrete adaptive admittance (paper eq. 1–3) producing an offset along the normal.

    Args:
        mass: Virtual mass m [kg].
        damping: Virtual damping b [N*s/m].
        sigma: Adaptation rate sigma [-] (> 0; stability needs ``b > m sigma / period``).
        period: Control period T [s] (8 ms: the Zu7's servo_j cycle, docs/facts.md#zu7-arm).
        max_offset: Largest |x_c| [m] (about the tissue layer's thickness).
        max_speed: Largest |x_c'| [m/s] in contact. A low rate limit inside the loop acts
            as a phase lag: 0.03 m/s made a 2x stiffness step ring and grow in PyBullet.
        approach_speed: Largest |x_c'| [m/s] while the measured force is below
            ``contact_force`` (after a contact loss, or before the first touch): it bounds
            the impact when the body is met again.
        contact_force: Force [N] below which the tool counts as out of contact.

    Raises:
        InvalidInput: for non-positive parameters or an unstable (m, b, sigma, T).
    """

    def __init__(
        self,
        mass: float = DEFAULT_MASS,
        damping: float = DEFAULT_DAMPING,
        sigma: float = DEFAULT_SIGMA,
        period: float = DEFAULT_PERIOD,
        *,
        max_offset: float = 0.06,
        max_speed: float = 0.15,
        approach_speed: float = 0.03,
        contact_force: float = 1.0,
    ) -> None:
        self.mass = positive("mass", mass)
        self.damping = positive("damping", damping)
        self.sigma = positive("sigma", sigma, allow_zero=True)
        self.period = positive("period", period)
        self.max_offset = positive("max_offset", max_offset)
        self.max_speed = positive("max_speed", max_speed)
        self.approach_speed = positive("approach_speed", approach_speed)
        self.contact_force = positive("contact_force", contact_force, allow_zero=True)
        if self.damping * self.period >= 2.0 * self.mass:
            raise InvalidInput(
                "damping",
                damping,
                f"< 2 mass / period = {2 * self.mass / self.period:.3g} N*s/m (beyond it the "
                "discrete damper update diverges; below mass / period it does not ring)",
            )
        if self.damping <= self.mass * self.sigma / self.period:
            raise InvalidInput(
                "damping",
                damping,
                f"> mass * sigma / period = {self.mass * self.sigma / self.period:.3g} N*s/m "
                "(Routh condition of the adaptive loop, see the module docstring)",
            )
        self.state = AdmittanceState()
        self._previous_error = 0.0  # f_e(t-T) - f_d(t-T) of eq. 2

    @property
    def stable(self) -> bool:
        """Whether the parameters satisfy the Routh condition ``b > m sigma / T``."""
        return self.damping > self.mass * self.sigma / self.period

    def reset(self, offset: float = 0.0, phi: float = 0.0) -> None:
        """Forget the history: offset [m] and phi [m/s] restart from the given values."""
        self.state = AdmittanceState(offset=float(offset), phi=float(phi))
        self._previous_error = 0.0

    def step(self, f_e: float, f_d: float, *, adapt: bool = True) -> float:
        """Advance one control period and return the new offset x_c [m].

        Args:
            f_e: Measured compressive contact force along the normal [N].
            f_d: Desired contact force [N].
            adapt: Update phi (eq. 2) this step; False freezes it (e.g. while the
                sensor reading is stale).
        """
        f_e = float(f_e)
        f_d = float(f_d)
        if not (math.isfinite(f_e) and math.isfinite(f_d)):
            raise InvalidInput("f_e, f_d", (f_e, f_d), "finite forces [N]")
        s = self.state
        m, b, T = self.mass, self.damping, self.period
        phi = s.phi
        if adapt and not s.saturated:
            # eq. 2: phi(t) = phi(t-T) + sigma (f_e(t-T) - f_d(t-T)) / b
            phi = phi + self.sigma * self._previous_error / b
        delta_f = f_d - f_e
        acc = (delta_f - b * s.velocity - b * phi) / m  # eq. 3, first line (b*phi, see above)
        vel = s.velocity + acc * T
        saturated = False
        limit = (
            self.max_speed
            if f_e >= self.contact_force
            else min(self.max_speed, self.approach_speed)
        )
        if abs(vel) > limit:
            vel = math.copysign(limit, vel)
            saturated = True
        pos = s.offset + vel * T
        if abs(pos) > self.max_offset:
            pos = math.copysign(self.max_offset, pos)
            vel = 0.0
            saturated = True
        self.state = AdmittanceState(pos, vel, acc, phi, delta_f, saturated)
        self._previous_error = f_e - f_d
        return pos


def closed_loop_matrix(
    mass: float, damping: float, sigma: float, period: float, stiffness: float,
    *, delay: int = 1, average: int = 1,
) -> np.ndarray:
    """One period of :meth:`AdaptiveAdmittance.step` (no clamp active) on a contact that is
    a linear spring: the map ``x(t) = A x(t-1)`` of the deviations from the equilibrium.

    The measured force is ``f_e(t) = K mean(u(t - delay), ..., u(t - delay - average + 1))``
    (``delay`` [periods] >= 1: the force read in a period comes from a command sent before
    it; ``average`` [samples]: vibrate's hold loop acts on the force averaged over one
    vibration period). The state is the offset's last ``delay + average - 1`` values, its
    rate, and, if ``sigma > 0``, ``phi`` and the previous force error of eq. 2 (with
    ``sigma = 0`` phi is a constant, not part of the loop).
    """
    m, b, T, K = float(mass), float(damping), float(period), float(stiffness)
    delay, average = int(delay), int(average)
    if delay < 1 or average < 1:
        raise InvalidInput("delay, average", (delay, average), "integers >= 1 [periods]")
    h = delay + average - 1  # offsets kept: u(t-1) ... u(t-h)
    adaptive = sigma > 0
    n = h + 1 + (2 if adaptive else 0)
    iv, ip, ie = h, h + 1, h + 2
    eye = np.eye(n)
    force = np.zeros(n)
    force[delay - 1 : delay - 1 + average] = K / average
    phi = eye[ip] + float(sigma) / b * eye[ie] if adaptive else np.zeros(n)  # eq. 2
    acc = (-force - b * eye[iv] - b * phi) / m  # eq. 3, f_d = 0 in deviations
    vel = eye[iv] + acc * T
    A = np.zeros((n, n))
    A[0] = eye[0] + vel * T
    A[1:h] = eye[: h - 1]
    A[iv] = vel
    if adaptive:
        A[ip], A[ie] = phi, force
    return A


def stability_margin(
    mass: float = DEFAULT_MASS,
    damping: float = DEFAULT_DAMPING,
    sigma: float = DEFAULT_SIGMA,
    period: float = DEFAULT_PERIOD,
    *,
    delay: int = 1,
    average: int = 1,
    upper: float = 1e9,
) -> float:
    """The largest contact stiffness K [N/m] for which the discrete loop is stable: the
    spectral radius of :func:`closed_loop_matrix` below 1 for every stiffness in (0, K].

    Swept over K on a geometric grid from 1 N/m to ``upper`` [N/m], then bisected between
    the last stable and the first unstable value; ``inf`` if none up to ``upper`` is
    unstable. The continuous-time argument of the module docstring (and the paper's
    reference) has no such bound.
    """
    positive("mass", mass)
    positive("damping", damping)
    positive("sigma", sigma, allow_zero=True)
    positive("period", period)

    def stable(k: float) -> bool:
        A = closed_loop_matrix(mass, damping, sigma, period, k, delay=delay, average=average)
        return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)

    grid = np.geomspace(1.0, float(upper), 200)
    lo = None
    for k in grid:
        if not stable(k):
            break
        lo = k
    else:
        return math.inf
    if lo is None:
        return 0.0
    hi = float(k)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return float(lo)


def characteristic_roots(
    mass: float, damping: float, sigma: float, period: float, stiffness: float
) -> np.ndarray:
    """Roots [1/s] of ``m s^3 + b s^2 + K s + sigma K / T`` (continuous model of the loop on
    a tissue of tangent stiffness K [N/m]); all real parts < 0 means the force converges."""
    return np.roots([mass, damping, stiffness, sigma * stiffness / period])


__all__ = [
    "DEFAULT_DAMPING",
    "DEFAULT_MASS",
    "DEFAULT_PERIOD",
    "DEFAULT_SIGMA",
    "AdaptiveAdmittance",
    "AdmittanceState",
    "characteristic_roots",
    "closed_loop_matrix",
    "stability_margin",
]
