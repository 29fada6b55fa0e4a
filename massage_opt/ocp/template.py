"""Cartesian templates of the techniques: where the tool should be over one cycle.

A template maps a time t in one arm cycle [0, period) to the tool position (world, m),
the tool z axis it should have (unit, world), the desired contact force f_d [N] and
whether the phase is a contact phase. It is evaluated at the OCP knots (as parameters
of the OCP) and at a finer resolution by the independent check.

- beat (paper section IV, movement 1 and its return, movement 2): from the strike at
  the target, lift ``amplitude`` along world z and ``shift`` along the body while
  rotating ``rotation`` about the body (X) axis, then return (a smaller ``amplitude``
  than the problem's scales the shift and rotation with it): a raised-cosine lift
  ``l(s) = (1 - cos 2 pi s) / 2`` so the cycle is smooth and periodic.
- press: on the normal line through the target, at the indentation the nominal tissue
  needs for f_d(t) (``Tissue.depth_for_force``; a feed-forward the admittance loop
  corrects).
- push (eq. 6): ``x = x0 - A cos(wt)`` along the body through the target (the paper's
  ``x0 + A sin(wt)`` a quarter period later: the cycle starts at the stroke's near end,
  where the palm is at rest along the body and the force profile lifts it off and lands
  it), on the skin, at the nominal indentation for f_d(t), the tool z axis along the
  local inward normal.
- vibrate: hold the indentation of the mean force on the target for the whole cycle (the
  hand's vibration module makes the 7.49 Hz oscillation, not the arm; the session's
  approach and retract bring the hand there and away).

A flat tool (the palm) is placed shallower by the skin's rise under its face
(:mod:`massage_opt.model.footprint`), which indents the body first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from massage_opt._io import jsonable
from massage_opt.model.body import Scene
from massage_opt.model.footprint import footprint_depth, sag
from massage_opt.problem import Problem
from massage_opt.techniques import get_technique

_GRID = 1024  # samples per cycle of the indentation before band-limiting
#: The push's lift-off (:meth:`Template._sweep_depth`): under the technique's ``lift_force``
#: the palm is raised, by LIFT_CLEARANCE [m] above the skin at f_d = 0.
LIFT_CLEARANCE = 0.003


class CycleForce:
    """Desired contact force over one planned arm cycle [N], built from a technique's
    fitted force profile: time-scaled to the cycle, scaled to the problem's peak force
    and zero outside the contact window.

    Attributes:
        profile: The technique's fitted profile (``massage_opt.techniques``).
        period: Arm cycle [s].
        scale: Force factor applied to the profile [-].
        window: (start, end) of the contact window [s] in the cycle (whole cycle if None).
        time_scale: Profile time per cycle time [-].
        phase: Fraction of a cycle [-] by which the cycle runs behind the clock (the
            second arm of an alternating beat: 0.5).
    """

    def __init__(
        self,
        profile: Any,
        period: float,
        scale: float = 1.0,
        window: tuple[float, float] | None = None,
        time_scale: float = 1.0,
        phase: float = 0.0,
        harmonics: int | None = None,
    ) -> None:
        self.profile = profile
        self.period = float(period)
        self.scale = float(scale)
        self.window = window
        self.time_scale = float(time_scale)
        self.phase = float(phase)
        self.harmonics = harmonics
        self.technique = getattr(profile, "technique", "")
        self._series: np.ndarray | None = None

    def __call__(self, t: Any) -> np.ndarray:
        """f_d [N] at times ``t`` [s] (wrapped into the cycle, shifted by its phase); with
        ``harmonics``, the profile's first harmonics of the cycle only: the force the
        band-limited feed-forward can deliver (a push's 10 ms landing peak is not)."""
        if self.harmonics is None:
            return self._exact(t)
        if self._series is None:
            grid = np.arange(_GRID) / _GRID * self.period
            self._series = np.fft.rfft(self._exact(grid))[: self.harmonics + 1] / _GRID
        return np.maximum(_fourier(self._series, self.period, t), 0.0)

    def _exact(self, t: Any) -> np.ndarray:
        tt = np.mod(np.asarray(t, dtype=float) - self.phase * self.period, self.period)
        if self.window is None:
            f = self.scale * np.asarray(self.profile(tt * self.time_scale), dtype=float)
        else:
            a, b = self.window
            inside = (tt >= a) & (tt <= b)
            f = np.where(
                inside, self.scale * np.asarray(self.profile((tt - a) * self.time_scale)), 0.0
            )
        return np.maximum(f, 0.0)

    def to_dict(self) -> dict[str, Any]:
        params = getattr(self.profile, "params", {})
        return {
            "technique": self.technique,
            "period": self.period,
            "scale": self.scale,
            "window": list(self.window) if self.window else None,
            "time_scale": self.time_scale,
            "phase": self.phase,
            "harmonics": self.harmonics,
            "profile_variant": next(
                (name for name, cls in get_technique(self.technique).profiles.items()
                 if type(self.profile) is cls), None) if self.technique else None,  # fmt: skip
            "profile_period": float(getattr(self.profile, "period", 0.0)),
            "profile_params": jsonable(params),
        }


@dataclass(frozen=True)
class TemplateSample:
    """Template values at times t (K,).

    Attributes:
        t: Cycle times [s] (K,).
        position: Tool position, world (K, 3) [m].
        z_axis: Desired tool z axis, world unit (K, 3).
        f_d: Desired contact force (K,) [N].
        contact: Contact phase flag (K,) (indentation allowed there).
        depth_limit: Largest allowed indentation (K,) [m] (ISO/TS 15066 force limit of the
            region through the nominal tissue, capped by the tissue thickness).
        sag: How far the skin rises above the tool's face within its footprint (K,) [m]
            (:func:`massage_opt.model.footprint.sag`): the tool indents the body by the
            frame's depth plus this. None: a point tool (0).
    """

    t: np.ndarray
    position: np.ndarray
    z_axis: np.ndarray
    f_d: np.ndarray
    contact: np.ndarray
    depth_limit: np.ndarray
    sag: np.ndarray | None = None


def _rotate(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of vector ``v`` (3,) about unit ``axis`` by angles (K,) [rad]."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + axis * (axis @ v) * (1.0 - c)


def _fourier(c: np.ndarray, period: float, t: Any) -> np.ndarray:
    """The real series of rfft coefficients ``c`` (already divided by their sample count)
    of a ``period`` [s] at times ``t`` [s]."""
    tt = np.asarray(t, dtype=float)
    w = 2.0 * math.pi / period
    out = np.full(tt.shape, c[0].real)
    for j in range(1, len(c)):
        out = out + 2.0 * (c[j].real * np.cos(j * w * tt) - c[j].imag * np.sin(j * w * tt))
    return out


def _smoothstep(x: np.ndarray) -> np.ndarray:
    """C2 ramp 0 -> 1 on [0, 1] (quintic)."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x**2)


class Template:
    """The Cartesian template of one problem in one scene, with a given cycle period [s]
    and amplitude [m] (the two values the feasibility search changes).

    Attributes:
        problem, scene: What it was built from.
        period: Arm cycle [s].
        amplitude: Stroke [m] (beat: vertical stroke; push: half stroke; else 0).
        force: The desired force over the cycle (:class:`CycleForce`).
    """

    def __init__(
        self,
        problem: Problem,
        scene: Scene,
        profile: Any,
        period: float | None = None,
        amplitude: float | None = None,
        knots: int | None = None,
    ) -> None:
        self.problem = problem
        self.scene = scene
        self.profile = profile
        self.knots = int(knots if knots is not None else problem.solver.knots)
        # a knot interval resolves a quarter of a harmonic's period at best: the
        # feed-forward and f_d keep no more harmonics than the plan's knots can follow
        self.harmonics = min(problem.motion.harmonics, max(1, self.knots // 4))
        self.period = float(period if period is not None else problem.timing.cycle_period)
        self.amplitude = float(amplitude if amplitude is not None else problem.motion.amplitude)
        target = scene.target(problem.target)
        self.target = target
        self.region = scene.region(problem.region or target.region)
        self.kind = get_technique(problem.technique)
        self.force = self._force()
        self._depth_series: np.ndarray | None = None
        self._limits: dict[str, float] = {}  # region -> its depth limit [m]

    # ---- force -------------------------------------------------------------------------
    def _force(self) -> CycleForce:
        profile = self.profile
        p_period = float(getattr(profile, "period", self.period))
        window = None
        if self.kind.vibration:
            # the hand vibrates at its own rate: keep the profile's time, but hold a whole
            # number of its envelopes per cycle (f_d is continuous from cycle to cycle)
            envelopes = max(1, round(self.period / p_period))
            time_scale = envelopes * p_period / self.period
        else:
            time_scale = p_period / self.period
        # the indentation is fed forward with the cycle's first motion.harmonics: f_d keeps
        # the same ones (what the plan delivers and the loop is asked to track)
        band = self.harmonics if self.kind.motion in _BAND_LIMITED else None
        probe = CycleForce(profile, self.period, 1.0, window, time_scale, 0.0, band)
        fmax = float(np.max(probe(np.linspace(0.0, self.period, 2001))))
        peak = self.problem.force.peak
        scale = peak / fmax if peak is not None and fmax > 0 else 1.0
        return CycleForce(profile, self.period, scale, window, time_scale,
                          self.problem.timing.phase, band)  # fmt: skip

    @property
    def peak_force(self) -> float:
        """The largest desired force of the cycle [N]."""
        return float(np.max(self.force(np.linspace(0.0, self.period, 2001))))

    # ---- geometry ----------------------------------------------------------------------
    def sample(self, t: Any) -> TemplateSample:
        """Template at cycle times ``t`` [s] (wrapped into [0, period))."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tt = np.mod(t, self.period)
        local = self._local(tt)
        pos, z = _MOTIONS[self.kind.motion](self, local, local / self.period)
        rise = self._sag(pos[:, 0], pos[:, 1])
        # the tool's lowest point is ``rise`` below the frame's height over the skin
        clearance = pos[:, 2] - self.scene.surface_height(pos[:, 0], pos[:, 1]) - rise
        contact = clearance < self.problem.constraints.position_tolerance
        limits = np.array([self._depth_limit(px, py) for px, py in pos[:, :2]])
        f_d = np.where(contact, self.force(tt), 0.0)
        return TemplateSample(tt, pos, z, f_d, contact, limits, rise)

    def _sag(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The skin's rise under the tool's face at skin points (x, y) [m] (module
        :mod:`massage_opt.model.footprint`): the frame sits that much shallower; 0 for a
        motion not in :data:`_SAGGED`."""
        if self.kind.motion not in _SAGGED:
            return np.zeros(np.broadcast(x, y).shape)
        return sag(self.scene, self.problem.tool, x, y)

    def _local(self, tt: np.ndarray) -> np.ndarray:
        """The cycle's own time [s] at clock times ``tt`` [s] (its phase applied)."""
        return np.mod(tt - self.problem.timing.phase * self.period, self.period)

    def _strike_basis(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """The strike point (indented for the peak force), the inward tool axis, the body
        axis, the lift (raised cosine, 0 at the strike) at phases ``s`` and world up."""
        p0, n0 = np.asarray(self.target.position), np.asarray(self.target.normal)
        depth = self.region.tissue.depth_for_force(self.peak_force)
        lift = 0.5 * (1.0 - np.cos(2.0 * math.pi * s))
        axis = np.asarray(self.scene.body_axis, dtype=float)
        return p0 - n0 * depth, -n0, axis, lift, np.array([0.0, 0.0, 1.0])

    def _strike(self, tt: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Beat (movement 1 and its return): lift, shift and tilt from the strike."""
        m = self.problem.motion
        bottom, inward, axis, lift, up = self._strike_basis(s)
        # a smaller stroke scales the whole of movement 1 (shift and rotation too)
        scale = self.amplitude / m.amplitude if m.amplitude > 0 else 0.0
        pos = bottom + lift[:, None] * (self.amplitude * up + scale * m.shift * axis)
        return pos, _rotate(inward, axis, np.radians(scale * m.rotation) * lift)

    def _normal(self, tt: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Press: on the normal through the target, at the indentation for f_d(t)."""
        p0, n0 = np.asarray(self.target.position), np.asarray(self.target.normal)
        tissue = self.region.tissue
        depth = self._band_limited(tt, lambda x, y, f: self._depths(x, y, f, tissue))
        depth = depth - self._sag(p0[0], p0[1])
        return p0 - n0 * depth[:, None], np.tile(-n0, (len(tt), 1))

    def _sweep(self, tt: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Push: x0 + A sin(wt) along the body, on the skin, at the indentation for f_d."""
        x, y = self._stroke_xy(tt)
        skin = np.stack([x, y, self.scene.surface_height(x, y)], axis=1)
        normal = self.scene.surface_normal(x, y)
        return skin - normal * self._sweep_depth(tt)[:, None], -normal

    def _sweep_depth(self, tt: np.ndarray) -> np.ndarray:
        """The push's frame depth [m] at times ``tt``: the tissue's indentation for f_d
        less the skin's rise under the palm, band-limited together. The rise alone has
        kinks where the skin turns from concave to convex; fed forward raw, the loop rang
        there. Without it the loop had to find a 0-5 mm offset that changes along the
        stroke (the hollow, the flank, the valley before the buttock): 5.1 N RMS of
        tracking against 3.2 N with it (5 cycles, patches).

        Where f_d falls under the technique's ``lift_force`` the palm is raised, up to
        :data:`LIFT_CLEARANCE` above the skin at f_d = 0: the plan lifts it off (the
        static inverse alone only brings it to the skin, and the band limit rounds that
        dip off before it gets there). The series is tapered (Lanczos' sigma factors): a
        truncated one rings after the lift-off's cusp over the whole stroke."""
        tool, lift_force = self.problem.tool, self.kind.lift_force

        def depth_of(x: np.ndarray, y: np.ndarray, f: np.ndarray) -> np.ndarray:
            under = np.maximum(1.0 - f / lift_force, 0.0) if lift_force > 0 else 0.0
            lift = LIFT_CLEARANCE * under
            return self._depths(x, y, f) - sag(self.scene, tool, x, y) - lift

        return self._band_limited(tt, depth_of, floor=None, taper=True)

    def _hold(self, tt: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vibrate: on the target along the normal, at the mean force's indentation, for the
        whole cycle (the expert's hand never leaves the point; the session's approach and
        retract bring it there and away)."""
        p0, n0 = np.asarray(self.target.position), np.asarray(self.target.normal)
        depth = self.region.tissue.depth_for_force(self.problem.force.mean)
        depth = depth - float(self._sag(p0[0], p0[1]))
        return np.tile(p0 - n0 * depth, (len(tt), 1)), np.tile(-n0, (len(tt), 1))

    def reference_at_amplitude(self, t: np.ndarray, amplitude: Any) -> tuple[Any, Any] | None:
        """Template positions (3, K) [m] and tool z axes (3, K) at cycle times ``t`` [s] as
        CasADi expressions of a symbolic ``amplitude`` [m] (for the maximum-stroke OCP);
        ``None`` for a technique without a stroke (press, vibrate).

        The same geometry as :meth:`sample`: it agrees with ``sample`` at any numeric
        amplitude (push: the indentation along the stroke is the one of the current
        amplitude, which only the region under the tool changes)."""
        symbolic = _SYMBOLIC.get(self.kind.motion)
        if symbolic is None or not self.kind.stroke:
            return None
        tt = self._local(np.mod(np.atleast_1d(np.asarray(t, dtype=float)), self.period))
        cols_p, cols_z = symbolic(self, tt, tt / self.period, amplitude)

        # numpy arithmetic with a CasADi scalar gives object arrays: make them columns
        def column(v: Any) -> Any:
            return ca.vertcat(v[0], v[1], v[2])

        return ca.horzcat(*map(column, cols_p)), ca.horzcat(*map(column, cols_z))

    def _strike_symbolic(self, tt: np.ndarray, s: np.ndarray, A: Any) -> tuple[list, list]:
        m = self.problem.motion
        bottom, v, axis, lift, up = self._strike_basis(s)
        ratio = A / m.amplitude
        cross, along = np.cross(axis, v), axis * (axis @ v)
        cols_p, cols_z = [], []
        for lk in lift:
            cols_p.append(bottom + lk * (A * up + ratio * m.shift * axis))
            angle = ratio * math.radians(m.rotation) * lk
            c, sn = ca.cos(angle), ca.sin(angle)
            cols_z.append(v * c + cross * sn + along * (1 - c))  # Rodrigues, as _rotate
        return cols_p, cols_z

    def _sweep_symbolic(self, tt: np.ndarray, s: np.ndarray, A: Any) -> tuple[list, list]:
        p0 = np.asarray(self.target.position)
        axis = np.asarray(self.scene.body_axis, dtype=float)
        depth = self._sweep_depth(tt)
        cols_p, cols_z = [], []
        for sk, dk in zip(s, depth, strict=True):
            sweep = A * float(_sweep_phase(sk))
            x, y = p0[0] + sweep * axis[0], p0[1] + sweep * axis[1]
            gx, gy = self.scene.surface_gradient(x, y)
            normal = ca.vertcat(-gx, -gy, 1.0)
            normal = normal / ca.norm_2(normal)
            skin = ca.vertcat(x, y, self.scene.surface_height(x, y))
            cols_p.append(skin - normal * dk)
            cols_z.append(-normal)
        return cols_p, cols_z

    def _depths(self, x: np.ndarray, y: np.ndarray, force: np.ndarray,
                tissue: Any = None) -> np.ndarray:  # fmt: skip
        """Static indentations [m] for ``force`` [N] at skin points (x, y) [m] (arrays),
        each capped at its tissue's thickness: ``tissue``'s, or the law of the regions under
        the tool's footprint there, each over its share of it
        (:func:`~massage_opt.model.footprint.footprint_depth`). By the region under the
        palm's centre alone, the depth stepped where the centre crossed the lumbar/hip
        boundary, while the palm meets both tissues over its whole width: the push's force
        dipped 3.5 N crossing into the hip and rose 3 N crossing back (x3 tissue: -8 and
        +10 N)."""
        x, y, force = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, force)))
        if tissue is not None:
            return tissue.capped_depth(force)
        return footprint_depth(self.scene, self.problem.tool, x, y, force, self.region.name)

    def _stroke_xy(self, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p0 = np.asarray(self.target.position)
        axis = np.asarray(self.scene.body_axis, dtype=float)
        if self.kind.motion != "sweep":
            return np.full_like(tt, p0[0]), np.full_like(tt, p0[1])
        sweep = self.amplitude * _sweep_phase(tt / self.period)
        return p0[0] + sweep * axis[0], p0[1] + sweep * axis[1]

    def _band_limited(self, tt: np.ndarray, depth_of: Any, floor: float | None = 0.0,
                      taper: bool = False) -> np.ndarray:  # fmt: skip
        """Nominal indentation [m] for f_d at times ``tt``, keeping only the first
        ``motion.harmonics`` harmonics of the cycle: the static inverse of the tissue law
        has an infinite slope at zero force, and a force step would ask the arm for an
        infinite jerk; the admittance loop corrects the rest of the force error. At least
        ``floor`` [m] (None: a frame depth that may be above the skin); ``taper``: the
        harmonics weighted by Lanczos' sigma factors, against Gibbs ringing."""
        if self._depth_series is None:
            grid = np.arange(_GRID) / _GRID * self.period
            x, y = self._stroke_xy(grid)
            f = self.force(grid + self.problem.timing.phase * self.period)  # clock time
            d = depth_of(x, y, f)
            series = np.fft.rfft(d)[: self.harmonics + 1] / _GRID
            if taper:
                series = series * np.sinc(np.arange(series.size) / series.size)
            self._depth_series = series
        depth = _fourier(self._depth_series, self.period, tt)
        return depth if floor is None else np.maximum(depth, floor)

    def _region_at(self, x: float, y: float):
        try:
            return self.scene.region_at(x, y)
        except Exception:
            return self.region

    def _depth_limit(self, x: float, y: float) -> float:
        region = self._region_at(x, y)
        if region.name not in self._limits:  # a region's, so once per region
            self._limits[region.name] = float(region.tissue.capped_depth(region.max_force))
        return self._limits[region.name]

    def describe(self) -> dict[str, float]:
        """The request this template encodes (for errors and plan metadata)."""
        return {"frequency": 1.0 / self.period, "period": self.period, "amplitude": self.amplitude}


def _sweep_phase(s: Any) -> Any:
    """The push's position along its stroke at cycle fraction ``s``, in half strokes: -1
    (the near end, where a cycle starts and the palm lands) to +1 (the far end) and back."""
    return -np.cos(2.0 * math.pi * np.asarray(s, dtype=float))


#: The template's geometry by :attr:`Technique.motion <massage_opt.techniques.Technique.motion>`:
#: numeric (``sample``) and, for a stroke, symbolic in the amplitude.
_MOTIONS = {"strike": Template._strike, "normal": Template._normal, "sweep": Template._sweep,
            "hold": Template._hold}  # fmt: skip
_SYMBOLIC = {"strike": Template._strike_symbolic, "sweep": Template._sweep_symbolic}
#: The motions whose indentation is fed forward band-limited (``motion.harmonics``).
_BAND_LIMITED = ("normal",)
#: The motions whose feed-forward places a flat tool by the skin's rise under its face (the
#: sweep's band-limited with its depth: :meth:`Template._sweep_depth`).
_SAGGED = ("normal", "hold", "sweep")


__all__ = ["CycleForce", "Template", "TemplateSample"]
