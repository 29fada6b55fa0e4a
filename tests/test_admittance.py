"""The adaptive admittance loop on a pure-numpy plant: Hunt–Crossley tissue, a robot that
follows its position command with a 10 ms lag, and the FT 300-S's 100 Hz sample-and-hold
with 0.1 N noise (docs/facts.md#ft-300-s-sensor). The controller is never told the stiffness."""

from __future__ import annotations

import numpy as np
import pytest

from massage_opt.control.admittance import AdaptiveAdmittance, characteristic_roots
from massage_opt.errors import InvalidInput
from massage_opt.model.body import default_scene

DT = 0.001  # plant integration step [s]
SETTLING = 3.0  # stated settling time to +-5 % of f_d [s], from 2 mm above the skin
OVERSHOOT = 20.0  # stated largest overshoot of the first contact above f_d [N]


def run_plant(controller, tissue, f_d, duration, *, start=-0.002, tau=0.01, seed=0, step=None):
    """Force [N] at each 1 ms plant step; ``step=(t, factor)`` scales k at time t."""
    rng = np.random.default_rng(seed)
    x = x_prev = start
    held = 0.0
    cmd = start
    forces = []
    period = int(round(controller.period / DT))
    for i in range(int(duration / DT)):
        t = i * DT
        if step is not None and abs(t - step[0]) < DT / 2:
            tissue = tissue.scaled(step[1])
        rate = (x - x_prev) / DT
        f = tissue.force(x, rate) if x > 0 else 0.0
        if i % 10 == 0:  # 100 Hz sensor, held between samples
            held = f + 0.1 * rng.standard_normal()
        if i % period == 0:
            cmd = start + controller.step(held, f_d(t) if callable(f_d) else f_d)
        x_prev = x
        x += (cmd - x) * DT / tau
        forces.append(f)
    return np.arange(len(forces)) * DT, np.array(forces)


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("region", ["lumbar", "hip"])
def test_converges_on_untuned_stiffness(factor, region):
    scene = default_scene()
    reg = scene.regions[region]
    tissue = reg.tissue.scaled(factor)
    for f_d in (15.0, 40.0):
        t, f = run_plant(AdaptiveAdmittance(), tissue, f_d, 4.0)
        outside = np.flatnonzero(np.abs(f - f_d) > 0.05 * f_d)
        settle = t[outside[-1]] if outside.size else 0.0
        assert settle < SETTLING, f"settled after {settle:.2f} s"
        assert np.abs(f[t > 3.5] - f_d).max() < 0.02 * f_d
        assert f.max() < reg.max_force  # never above the region's ISO/TS 15066 limit
        assert f.max() < f_d + OVERSHOOT


def test_stiffness_step_mid_press_bounded_and_recovers():
    reg = default_scene().regions["lumbar"]
    f_d = 30.0
    t, f = run_plant(AdaptiveAdmittance(), reg.tissue, f_d, 4.5, step=(3.0, 2.0))
    after = t > 3.0
    assert f[after].max() < 2.0 * f_d * 1.1  # bounded: k doubles at a fixed depth, then falls
    assert f[after].max() < reg.max_force
    assert np.abs(f[t > 4.0] - f_d).max() < 0.05 * f_d  # and recovers within 1 s


def test_phi_sign_drives_tool_deeper_when_force_is_low():
    c = AdaptiveAdmittance()
    for _ in range(10):
        c.step(0.0, 1.0)  # force too low (small error: no clamp active)
    assert c.state.phi < 0  # the bias pushes along +x_c ...
    assert c.state.offset > 0 and c.state.velocity > 0  # ... i.e. deeper into the body


def test_opposite_phi_sign_diverges():
    # phi += sigma (f_d - f_e) / b is the same loop with sigma < 0: the constant term of
    # the characteristic polynomial turns negative and a root crosses into the right half.
    for k in (2500.0, 5000.0, 12000.0):
        assert np.all(characteristic_roots(8.0, 800.0, 0.02, 0.008, k).real < 0)
        assert np.any(characteristic_roots(8.0, 800.0, -0.02, 0.008, k).real > 0)

    class Flipped(AdaptiveAdmittance):
        def step(self, f_e, f_d, *, adapt=True):
            self.sigma = -abs(self.sigma)
            return super().step(f_e, f_d, adapt=adapt)

    tissue = default_scene().regions["lumbar"].tissue
    _, good = run_plant(AdaptiveAdmittance(), tissue, 30.0, 4.0)
    _, bad = run_plant(Flipped(), tissue, 30.0, 4.0)
    assert np.abs(good[-500:] - 30.0).max() < 1.5
    assert np.abs(bad[-500:] - 30.0).max() > 10.0


def test_routh_condition_is_enforced():
    with pytest.raises(InvalidInput):
        AdaptiveAdmittance(mass=1.0, damping=20.0, sigma=0.2, period=0.01)
    with pytest.raises(InvalidInput):  # b T >= 2 m: the discrete damper diverges
        AdaptiveAdmittance(mass=1.0, damping=300.0, sigma=0.0, period=0.008)
    with pytest.raises(InvalidInput):
        AdaptiveAdmittance(mass=-1.0)
    with pytest.raises(InvalidInput):
        AdaptiveAdmittance().step(float("nan"), 10.0)


def test_lost_contact_does_not_wind_up():
    c = AdaptiveAdmittance(approach_speed=0.03)
    for _ in range(500):  # 4 s without contact
        c.step(0.0, 30.0)
    assert c.state.velocity <= 0.03 + 1e-12
    assert c.state.offset <= c.max_offset


def test_cycle_learning_reduces_a_repeating_error():
    from massage_opt.control.correction import CycleLearning

    # plant: force = f_d + disturbance(phase) + k * offset (deeper presses harder)
    n, k = 100, 6000.0
    phase = np.arange(n) / n
    disturbance = 8.0 * np.sin(2 * np.pi * phase)
    learner = CycleLearning(n, lead=0)
    offset = 0.0
    for _cycle in range(8):
        for j in range(n):
            error = -(disturbance[j] + k * offset)  # f_d - f
            offset = learner.step(j, error)
    assert learner.history[0] > 5.0
    assert learner.history[-1] < 0.3 * learner.history[0]


def test_beat_correction_converges_on_unknown_stiffness():
    from massage_opt.control.correction import BeatCorrection

    for k_true in (4000.0, 8000.0, 16000.0):  # 0.5x, 1x, 2x the nominal
        corr = BeatCorrection()
        delta, t = 0.0, 0.0
        for _strike in range(12):
            peak = max(0.0, 50.0 + k_true * delta)  # deeper stroke -> harder strike
            for f_d, f in ((70.0, peak), (0.0, 0.0)):
                for _ in range(10):
                    delta = corr.step(t, f_d, f if f_d > 0 else 0.0, return_time=0.05)
                    t += 0.008
        assert abs(corr.strikes[-1].measured_peak - 70.0) < 2.0


def _spring_loop(controller, k, periods, delay=1, f_d=30.0, kick=1e-9):
    """The controller on a linear spring read ``delay`` periods late; the offset's deviation
    from the equilibrium [m] every period, until a clamp acts (the loop is linear before)."""
    u0 = f_d / k
    history = [u0 + kick] * delay  # offsets commanded, newest last
    controller.reset(offset=u0 + kick)
    out = []
    for _ in range(periods):
        u = controller.step(k * history[-delay], f_d)
        if controller.state.saturated:
            break
        history.append(u)
        out.append(u - u0)
    return np.array(out)


def test_stability_margin_of_the_discrete_loop():
    from massage_opt.control.admittance import stability_margin

    m, b, T = 8.0, 800.0, 0.008
    # sigma = 0, one period late: the explicit damper on a spring, K < (4 m - 2 b T) / T^2
    assert stability_margin(m, b, 0.0, T) == pytest.approx((4 * m - 2 * b * T) / T**2, rel=1e-6)
    margins = [stability_margin(delay=d) for d in (1, 2, 3)]  # the defaults
    assert margins == sorted(margins, reverse=True)  # a later force reading: a lower margin
    assert margins[0] == pytest.approx(303.0e3, rel=1e-3)
    assert margins[2] == pytest.approx(58.75e3, rel=1e-3)
    assert margins[2] > 3 * 15.0e3  # a back is at most about 15 N/mm
    # the margin is the implementation's: AdaptiveAdmittance.step on a spring just inside
    # it settles, just outside it grows (until a clamp acts)
    for delay, k_max in ((1, margins[0]), (3, margins[2])):
        inside = _spring_loop(AdaptiveAdmittance(), 0.9 * k_max, 1500, delay)
        outside = _spring_loop(AdaptiveAdmittance(), 1.1 * k_max, 1500, delay)
        assert len(inside) == 1500 and np.abs(inside[-50:]).max() < 1e-3 * 1e-9
        assert np.abs(outside[-10:]).max() > 1e3 * 1e-9
