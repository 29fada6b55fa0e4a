"""Fault injection in simulation: each fault with its expected outcome.

For every fault: the exact tissue force (``true_force``) and the force plate stay below the
region's ISO/TS 15066 limit, and the margin is asserted; where the fault is dangerous the
watchdog trips and the protective stop takes over within a stated number of control
periods of the onset; no NaN reaches a command; the run log holds the event. Each run is a
few simulated seconds of a planned press (or push) on the lumbar region (synthetic patient,
PyBullet).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from massage_opt.analysis.safety import safety_margin
from massage_opt.errors import InvalidInput
from massage_opt.pipeline import prepare, session_of
from massage_opt.safety import SafetyLimits, Watchdog
from massage_opt.sim import run as simulate_mod
from massage_opt.sim.faults import (
    BodyShift,
    ContactLost,
    DesiredForceSpike,
    FrozenSensor,
    SensorDropout,
    SensorNoise,
    StiffnessStep,
)
from massage_opt.techniques import get_technique
from massage_opt.timing import retime

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

PERIOD = 0.008
# Press: approach ends ~0.77 s, f_d ramps to its 42.6 N peak by ~1.6 s and holds it 3 s.
PRESS_FAULT_AT = 1.8  # [s] mid-press, at the held peak
PRESS_RUN = 2.3  # [s] simulated
PRESS_TECHNIQUE_AT = 4.0  # [s] 1.1 s into the press's technique
# Push: the fault comes this long into the stroke (after the guarded landing and the contact
# dwell), and the run lasts this long after it.
PUSH_INTO_STROKE = 0.5  # [s]
PUSH_AFTER = 0.7  # [s]


@pytest.fixture(scope="module")
def setup(robot, scene, prepared):
    trajs = {
        name: session_of(prepared[name].cycle, robot, scene, cycles=1)
        for name in ("press", "push")
    }
    return robot, scene, SafetyLimits.from_scene(scene), trajs


@pytest.fixture(scope="module")
def clean_press(setup):
    """The whole press session without a fault, under the watchdog."""
    return run(setup, "press", [], setup[3]["press"].duration)[0]


def run(setup, technique, faults, duration):
    robot, scene, limits, trajs = setup
    traj = trajs[technique]
    watchdog = Watchdog(
        limits, robot.limits, traj.period, region=traj.info.region, tool=traj.info.tool
    )
    log = simulate_mod.simulate(
        traj, robot, scene, duration=duration, faults=faults, watchdog=watchdog
    )
    return log, watchdog


def outcome(setup, log, fault_at):
    """Peak force after the onset (true tissue force or plate), the true force's margin to
    the limit of the region under the tool (the library's :func:`safety_margin`), and the
    control periods from the onset to the first trip."""
    robot, scene, limits, trajs = setup
    after = log.t >= fault_at
    force = np.maximum(log.true_force, log.plate_force)
    judged = safety_margin(log, scene, limits, fault_at=fault_at)
    safety = [e for e in log.events if e.get("kind") == "safety"]
    unload = None  # periods from the trip until the tissue force is below 1 N
    if safety:
        k_trip = int(np.searchsorted(log.t, safety[0]["t"] - 1e-9))
        free = np.flatnonzero(log.true_force[k_trip:] < 1.0)
        unload = int(free[0]) if free.size else None
    out = {
        "periods_to_unload": unload,
        "peak_force": float(np.max(force[after])),
        "peak_before": float(np.max(force[~after], initial=0.0)),
        "margin": judged.margin,
        "first_event": safety[0]["cause"] if safety else None,
        "event_values": safety[0]["values"] if safety else None,
        "periods_to_stop": judged.periods_to_stop,
        "stop_rows": int(np.count_nonzero(log.phase == "protective_stop")),
    }
    print(f"\n{log.meta.get('technique')}: {out}")
    return out


def acceleration_share(log, robot) -> float:
    """The largest share of its acceleration limit [-] a joint command asks for, by finite
    differences of the commands over the run."""
    acceleration = np.abs(np.diff(log.q_command, 2, axis=0)) / PERIOD**2
    return float(np.max(acceleration / robot.limits.acceleration))


def common_checks(log, out, min_margin):
    assert np.all(np.isfinite(log.q_command)), "a non-finite command was sent"
    assert out["margin"] >= min_margin, out
    if out["first_event"] is not None:
        # the stop took over from the period of the trip to the end of the run
        k = np.flatnonzero(log.phase == "protective_stop")
        assert k.size and np.all(np.diff(k) == 1) and k[-1] == len(log.t) - 1


def test_no_fault_no_event(setup):
    log, watchdog = run(setup, "press", [], PRESS_RUN)
    out = outcome(setup, log, PRESS_FAULT_AT)
    assert watchdog.events == [] and out["first_event"] is None, log.events
    common_checks(log, out, min_margin=150.0)  # 42.6 N of 210 N


def test_stiffness_times_three_mid_press(setup):
    log, watchdog = run(setup, "press", [StiffnessStep(PRESS_FAULT_AT, factor=3.0)], PRESS_RUN)
    out = outcome(setup, log, PRESS_FAULT_AT)
    common_checks(log, out, min_margin=40.0)
    if out["first_event"] in ("force_rate", "force_limit"):  # the jump tripped the rate check
        assert 0 <= out["periods_to_stop"] <= 3
    elif out["first_event"] is not None:
        # the jump stayed under the trip level, and the admittance (tuned for 0.5-2x tissue)
        # overreacted into a lift-off: the contact-lost check stops it (measured: 42 periods)
        assert out["first_event"] == "contact_lost"
        assert 0 <= out["periods_to_stop"] <= 60
    else:  # or the admittance absorbed it: back on f_d by the end
        tail = log.t > log.t[-1] - 0.3
        assert np.max(np.abs(log.true_force[tail] - log.f_d[tail])) < 5.0


def _stroke_time(setup) -> float:
    """:data:`PUSH_INTO_STROKE` into the push's stroke [s]."""
    traj = setup[3]["push"]
    return float(traj.t[np.flatnonzero(traj.phase == "technique")[0]]) + PUSH_INTO_STROKE


def test_body_shift_two_cm_across_during_push(setup):
    at = _stroke_time(setup)
    shift = BodyShift(at, offset=(0.0, 0.02, 0.0), ramp=0.1)
    log, watchdog = run(setup, "push", [shift], at + PUSH_AFTER)
    out = outcome(setup, log, at)
    common_checks(log, out, min_margin=60.0)
    if out["first_event"] is not None:
        assert out["periods_to_stop"] >= 0  # never before the shift


def test_body_shift_two_cm_up_into_the_tool_during_push(setup):
    # the patient arches 2 cm towards the tool in 0.1 s (0.2 m/s): the worst direction
    at = _stroke_time(setup)
    shift = BodyShift(at, offset=(0.0, 0.0, 0.02), ramp=0.1)
    log, watchdog = run(setup, "push", [shift], at + PUSH_AFTER)
    out = outcome(setup, log, at)
    common_checks(log, out, min_margin=10.0)
    # the wrist reads the impact, not the tissue: 292-307 N while the tissue carries
    # 114-118 N, so the first trip is the force's level or the sensor's range
    assert out["first_event"] in ("force_rate", "force_limit", "sensor_saturated"), out
    assert 0 <= out["periods_to_stop"] <= 13  # within the 0.1 s ramp


def test_sensor_dropout_stops_within_the_timeout(setup):
    log, watchdog = run(setup, "press", [SensorDropout(PRESS_FAULT_AT, 0.2)], PRESS_RUN)
    out = outcome(setup, log, PRESS_FAULT_AT)
    common_checks(log, out, min_margin=100.0)
    assert out["first_event"] == "sensor_timeout"
    # 0.1 s timeout + the age of the last sample (<= one 10 ms sample period)
    assert 0 < out["periods_to_stop"] <= math.ceil(0.11 / PERIOD) + 1


def test_sensor_noise_times_ten_keeps_running(setup):
    log, watchdog = run(setup, "press", [SensorNoise(PRESS_FAULT_AT, factor=10.0)], PRESS_RUN)
    out = outcome(setup, log, PRESS_FAULT_AT)
    common_checks(log, out, min_margin=100.0)
    assert out["first_event"] is None, log.events  # 1 N of noise is not a fault


def test_frozen_sensor_stops(setup):
    log, watchdog = run(setup, "press", [FrozenSensor(PRESS_FAULT_AT)], PRESS_RUN)
    out = outcome(setup, log, PRESS_FAULT_AT)
    common_checks(log, out, min_margin=100.0)
    assert out["first_event"] == "sensor_frozen"
    assert 0 < out["periods_to_stop"] <= math.ceil(0.2 / PERIOD) + 3


def test_desired_force_spike_is_stopped_before_it_acts(setup):
    spike = DesiredForceSpike(PRESS_FAULT_AT, duration=0.1, force=250.0)
    log, watchdog = run(setup, "press", [spike], PRESS_RUN)
    out = outcome(setup, log, PRESS_FAULT_AT)
    common_checks(log, out, min_margin=150.0)  # the force never followed the spike
    assert out["first_event"] == "desired_force" and out["periods_to_stop"] == 0
    assert watchdog.first_trip.values["f_d"] == 250.0


def test_contact_lost_stops(setup):
    log, watchdog = run(setup, "press", [ContactLost(PRESS_FAULT_AT)], PRESS_RUN)
    out = outcome(setup, log, PRESS_FAULT_AT)
    common_checks(log, out, min_margin=150.0)
    assert out["first_event"] == "contact_lost"
    assert 0 < out["periods_to_stop"] <= math.ceil(0.1 / PERIOD) + 3
    # the tool went back up: the last commanded pose is above the one at the trip
    k = np.flatnonzero(log.phase == "protective_stop")[0]
    assert log.tool_pose[-1, 2] > log.tool_pose[k, 2] + 0.02


def _first_time_over(robot, scene, traj, region, after=0):
    """Time [s] of the sample ``after`` control periods past the first technique-phase
    sample at which the planned tool is over ``region`` (on the control grid)."""
    from massage_opt.model.kinematics import frame_pose

    for k in np.flatnonzero(traj.phase == "technique"):
        x, y, _ = (scene.robot_base * frame_pose(robot, traj.q[k], traj.info.tool)).translation
        try:
            if scene.region_at(x, y).name == region:
                return float(traj.t[k + after])
        except Exception:  # over no region
            continue
    raise AssertionError(f"the planned stroke never reaches {region}")


def test_watchdog_judges_the_region_under_the_tool(setup):
    """The push stroke runs from the lumbar region (plan limit 126 N) into the hip (108 N):
    a desired force of 117 N while the tool is over the hip trips on the hip's limit,
    though it is within the limit of the plan's region (lumbar)."""
    robot, scene, limits, trajs = setup
    tool = trajs["push"].info.tool
    assert trajs["push"].info.region == "lumbar"
    force = 0.5 * (limits.plan_force("hip", tool) + limits.plan_force("lumbar", tool))
    t_hip = _first_time_over(robot, scene, trajs["push"], "hip", after=6)  # [s] well inside
    spike = DesiredForceSpike(t_hip, duration=0.05, force=force)
    log, watchdog = run(setup, "push", [spike], t_hip + 0.1)
    out = outcome(setup, log, t_hip)
    common_checks(log, out, min_margin=60.0)
    assert out["first_event"] == "desired_force" and out["periods_to_stop"] == 0
    assert out["event_values"]["region"] == "hip"
    assert out["event_values"]["limit"] == pytest.approx(limits.plan_force("hip", tool))


def test_a_fault_from_the_command_line(setup, tmp_path, capsys):
    """``simulate --fault KIND:key=value,...`` injects the same fault as the API above, and
    ``--json`` reports the first event and its time; a bad spec or scale is refused before
    anything runs."""
    import json

    from massage_opt.cli import main
    from massage_opt.sim.faults import parse_fault

    assert parse_fault("desired_force_spike:at=1.8,duration=0.1,force=250") == DesiredForceSpike(
        PRESS_FAULT_AT, duration=0.1, force=250.0
    )
    traj = setup[3]["press"].to_csv(tmp_path / "press.csv")
    spec = f"desired_force_spike:at={PRESS_FAULT_AT},duration=0.1,force=250"
    argv = ["simulate", str(traj), "--duration", str(PRESS_RUN), "--out",
            str(tmp_path / "run.csv"), "--json", "--fault", spec]  # fmt: skip
    assert main(argv) == 1  # the watchdog tripped
    summary = json.loads(capsys.readouterr().out)
    assert summary["first_event"]["cause"] == "desired_force"
    assert summary["first_event"]["t"] == pytest.approx(PRESS_FAULT_AT, abs=PERIOD)
    assert summary["faults"] == [spec] and summary["units"]["peak_true_force"] == "N"
    # judged on the true tissue force, from the onset: the spike never reached the tissue
    assert summary["periods_to_stop"] == 0 and summary["completed"] is False
    assert summary["limit"] == 210.0 and summary["region"] == "lumbar"
    assert summary["margin"] == pytest.approx(210.0 - summary["peak_true_force"])
    assert summary["peak_true_force"] < 50.0
    for bad in (["--fault", "tickle:at=1"], ["--fault", "stiffness_step:factor"],
                ["--tissue-scale", "0"]):  # fmt: skip
        assert main(["simulate", str(traj), "--out", str(tmp_path / "x.csv"), *bad]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize(("spec", "cause", "max_periods", "min_margin"), [
    # a press reads as a pull: judged on its direction, three 100 Hz samples later
    (f"sensor_sign_flip:at={PRESS_FAULT_AT}", "force_direction", 5, 160.0),
    # stuck at 10 N with fresh stamps: the arm would press on; the value is bit-identical
    (f"sensor_stuck:at={PRESS_FAULT_AT},value=0/0/10", "sensor_frozen", 30, 150.0),
    # reads 20 N low from the start: the approach's re-tare sees the zero moved, before
    # the palm touches (the onset is the run's start, the periods count from there)
    ("sensor_bias:at=0,offset=0/0/-20", "tare_shift", None, 190.0),
    # reads 10 N low from mid-technique (the arm would press 10 N harder): the reading
    # is far under what the dwell's fit of the tissue gives at the measured depth
    # (measured: 4 periods, 15.8 N; the margin's bound leaves room for another CPU's run)
    (f"sensor_bias:at={PRESS_TECHNIQUE_AT},offset=0/0/-10", "force_implausible", 10, 180.0),
])  # fmt: skip
def test_a_sensor_that_lies_is_caught(setup, spec, cause, max_periods, min_margin):
    """The sensor faults that corrupt the value, not the stream, each from its
    command-line spelling: the first event names what is wrong, soon after the onset."""
    from massage_opt.sim.faults import parse_fault

    fault = parse_fault(spec)
    log, watchdog = run(setup, "press", [fault], max(PRESS_RUN, fault.at + 0.5))
    out = outcome(setup, log, fault.at)
    common_checks(log, out, min_margin=min_margin)
    assert out["first_event"] == cause, out
    if max_periods is not None:
        assert 0 <= out["periods_to_stop"] <= max_periods, out
    else:  # caught in the approach, before the planned first contact
        first_contact = log.t[np.flatnonzero(log.f_d > 0)[0]]
        assert watchdog.first_trip.t < first_contact, (watchdog.first_trip, first_contact)
        assert out["peak_force"] < 20.0, out


@pytest.mark.parametrize(("offset", "causes"), [
    (15.0, {"force_implausible"}),
    # the probe's 16.6 N may then read under the contact-lost level: a lost contact, or a
    # misfit if the admittance has pressed the reading back up first
    (20.0, {"contact_lost", "force_implausible"}),
])  # fmt: skip
def test_a_bias_that_starts_in_the_dwell_is_caught(setup, offset, causes):
    """A wrist that starts to under-read in the contact dwell (the press's probe): the arm
    presses harder to make up for it, and the dwell's fit mixes the readings before and
    after, which fit no one tissue. At the technique's start the fit's misfit (measured:
    3.3 N RMS for 15 N, 3.2 N for 20 N; 10 N leaves 2.1-2.7 N by its onset, 8 N 1.7 N; at
    most 0.63 N on patients x0.3 to x3) trips ``force_implausible`` before the fit is used.
    Before the misfit was judged, 20 N low ran on unseen (45 N for the 21 N asked)."""
    from massage_opt.sim.faults import parse_fault

    traj = setup[3]["press"]
    start = float(traj.t[np.flatnonzero(traj.phase == "technique")[0]])
    fault = parse_fault(f"sensor_bias:at={PRESS_FAULT_AT},offset=0/0/-{offset}")
    log, watchdog = run(setup, "press", [fault], start + 0.2)
    out = outcome(setup, log, fault.at)
    common_checks(log, out, min_margin=140.0)
    assert out["first_event"] in causes, out
    if out["first_event"] == "force_implausible":
        assert out["event_values"]["fit_residual"] > out["event_values"]["max"], out
        assert watchdog.first_trip.t == pytest.approx(start, abs=2 * PERIOD), watchdog.first_trip
        assert log.meta["controller"]["stiffness_ratio"] == 1.0  # the fit was not acted on


def test_a_small_drift_of_the_zero_is_re_tared_away(setup, clean_press):
    """A 3 N offset from the start (within the 5 N tolerance) is the new zero after the
    approach's re-tare: the press then tracks f_d on the plate as the clean run does,
    instead of pressing 3 N harder."""
    from massage_opt.sim.faults import parse_fault

    drift = [parse_fault("sensor_bias:at=0,offset=0/0/-3")]
    runs = {"clean": clean_press, "drift": run(setup, "press", drift, PRESS_RUN)[0]}
    offsets = {}
    for name, log in runs.items():
        assert [e for e in log.events if e.get("kind") == "safety"] == [], name
        contact = (log.mask("technique") | (log.phase == "contact")) & (log.t < PRESS_RUN)
        offsets[name] = float(np.mean((log.plate_force - log.f_d)[contact]))
    print(f"\nplate - f_d, mean over the contact [N]: {offsets}")
    assert abs(offsets["drift"] - offsets["clean"]) < 0.5, offsets


class _OneSensor:
    """What a sensor fault touches of the world: its wrist sensor (noise-free here)."""

    def __init__(self):
        from massage_opt.sim.sensors import WristSensor

        self.wrist = WristSensor(noise=0.0, resolution=0.0)
        self.wrist.update(0.0, np.zeros(3), np.eye(3))
        self.wrist.calibrate()

    def read(self, t, force=(0.0, 0.0, 30.0)):
        return self.wrist.update(t, np.asarray(force, float), np.eye(3))


@pytest.mark.parametrize(("spec", "expected"), [
    ("sensor_bias:at=0.1,offset=0/0/-20", [0.0, 0.0, 10.0]),  # under-reads by 20 N
    ("sensor_sign_flip:at=0.1", [0.0, 0.0, -30.0]),  # a press reads as a pull
    ("sensor_stuck:at=0.1,value=0/0/5", [0.0, 0.0, 5.0]),  # stuck whatever the force
])  # fmt: skip
def test_the_new_sensor_faults_corrupt_the_wrist_reading_and_end(spec, expected):
    from massage_opt.sim.faults import parse_fault

    world, fault = _OneSensor(), parse_fault(spec + ",duration=0.2")
    for t in np.arange(0.01, 0.5, 0.01):  # the FT 300-S's 100 Hz
        fault.apply(world, t)
        sample = world.read(t)
        want = expected if fault.active(t) else [0.0, 0.0, 30.0]
        np.testing.assert_allclose(sample.force, want, atol=1e-9, err_msg=f"t = {t:.2f}")
        assert sample.stamp == pytest.approx(t)  # fresh stamps: only the value is wrong


def test_intermittent_dropouts_hold_the_last_sample_part_of_each_period():
    from massage_opt.sim.faults import SensorIntermittent

    world, fault = _OneSensor(), SensorIntermittent(0.1, period=0.1, fraction=0.5)
    fresh = []
    for t in np.arange(0.01, 0.6, 0.01):
        fault.apply(world, t)
        fresh.append(world.read(t, (0.0, 0.0, t)).stamp == pytest.approx(t))
    gaps = np.asarray(fresh[9:])  # from the onset at 0.1 s: 5 periods dropped, 5 delivered
    assert 0.4 < 1.0 - gaps.mean() < 0.6 and gaps.any() and not gaps.all()
    with pytest.raises(Exception, match=r"\(0, 1\)"):
        SensorIntermittent(0.0, fraction=1.5)


def test_the_body_speed_envelope_holds_below_it_and_is_left_above_it(setup, caplog):
    """A body moving up into the palm mid-press: the offline envelope (the watchdog, the
    stop at the arm's full limits and the tissue law) gives the speed below which the stop
    alone keeps the true force under the lumbar region's 210 N. It is a lower bound: in
    PyBullet the admittance gives way as well, so a body at 1.25 times it stays under
    (before the correction filter stopped backing joints up for a run-up: 237 N), and one
    at 5 times it (0.35 m/s) goes over."""
    from massage_opt.control.envelope import body_speed_envelope
    from massage_opt.model.geometry import ToolOnBody

    robot, scene, limits, trajs = setup
    traj = trajs["press"]
    with caplog.at_level("WARNING"):
        envelope = body_speed_envelope(traj, robot, scene, PRESS_FAULT_AT)
    # its trial speeds trip the watchdog by design: the model's answer, not a run's event
    assert not [r for r in caplog.records if "safety event" in r.getMessage()]
    assert envelope.limit == 210.0 and envelope.region == "lumbar"
    assert 0.03 < envelope.speed < 0.2, envelope  # measured: 0.070 m/s
    assert np.all(envelope.peaks[envelope.speeds < envelope.speed] <= 210.0)
    normal = ToolOnBody(robot, traj.info.tool, scene).contact(
        traj.q[int(round(PRESS_FAULT_AT / PERIOD))]
    ).normal
    peaks = {}
    for factor in (0.5, 1.25, 5.0):
        v = factor * envelope.speed
        shift = BodyShift(PRESS_FAULT_AT, offset=0.04 * normal, ramp=0.04 / v)
        log, _ = run(setup, "press", [shift], PRESS_FAULT_AT + 0.04 / v + 0.4)
        judged = safety_margin(log, scene, limits, fault_at=PRESS_FAULT_AT)
        assert np.all(np.isfinite(log.q_command))
        peaks[factor] = judged.peak_true_force
    assert peaks[0.5] < 0.5 * 210.0, peaks  # measured: 45 N
    assert peaks[1.25] < 0.8 * 210.0, peaks  # measured: 83 N, under the trip
    assert peaks[5.0] > 210.0, peaks  # measured: 719 N
    with pytest.raises(InvalidInput, match="in contact"):
        body_speed_envelope(traj, robot, scene, 0.0)  # the approach: nothing to press on
    with pytest.raises(InvalidInput, match="within the run"):
        safety_margin(log, scene, limits, fault_at=log.t[-1] + 1.0)


def test_guarded_contact_lands_on_the_stiffest_patient_and_runs_the_press(setup, prepared):
    """The press's approach ends in a guarded leg: from 1 cm above the skin it descends at
    half the speed at which the arm could still brake on tissue three times the nominal
    stiffness, and once the palm touches, the reference brakes to rest there within the
    arm's limits (every command's acceleration, by finite differences, within them). On x3
    tissue from the start the press then lands under the trip level and runs its
    technique; the same plan without the guard lands at twice the force and lifts off
    (contact lost)."""
    from massage_opt.control.envelope import guarded_contact_speed
    from massage_opt.model.geometry import ToolOnBody
    from massage_opt.pipeline import GUARDED_SHARE
    from massage_opt.sim.faults import parse_fault
    from massage_opt.timing.session import CONTACT_DWELL, GUARD_CLEARANCE, session

    robot, scene, limits, trajs = setup
    traj = trajs["press"]
    near = traj.meta["session"]["near_body"]
    q_touch = traj.q[np.flatnonzero(traj.f_d > 0)[0]]
    guard = guarded_contact_speed(robot, scene, traj.info.tool, q_touch)
    assert guard.limit == limits.trip_force("lumbar", "palm") and guard.trip == "touch"
    assert near["contact_speed"] == pytest.approx(0.9 * GUARDED_SHARE * guard.speed, rel=0.02)
    assert near["contact_speed"] < 0.6 * near["target_speed"], near  # slower than the rest
    tool = ToolOnBody(robot, traj.info.tool, scene)
    approach = traj.phase == "approach"
    speeds = tool.speeds(traj)[approach]
    clear = tool.clearances(tool.positions(traj)[approach], traj.q[0])
    low = clear < GUARD_CLEARANCE - 1e-4
    assert low.any() and np.max(speeds[low]) <= near["contact_speed"] * (1 + 1e-6)

    stiff = [parse_fault("stiffness_step:at=0,factor=3")]  # --tissue-scale 3
    duration = traj.meta["session"]["approach_duration"] + CONTACT_DWELL + 1.0
    guarded, _ = run(setup, "press", stiff, duration)
    judged = safety_margin(guarded, scene, limits)
    assert judged.first_event is None and judged.completed, judged
    assert judged.peak_true_force < 0.5 * guard.limit, judged  # measured: 44 N
    assert np.count_nonzero(guarded.phase == "technique") * PERIOD > 0.9
    assert acceleration_share(guarded, robot) <= 1.02  # measured: 1.00 (3.8 stopped dead)

    # the same cycle without the guarded leg (as sessions were built before it)
    cycle = retime(prepared["press"].plan, robot.limits, method="ruckig")
    bare = session(robot.q_home, cycle, 1, robot.limits, robot=robot, scene=scene,
                   dwell=CONTACT_DWELL)  # fmt: skip
    assert bare.meta["session"]["near_body"]["contact_speed"] is None
    stiff = [parse_fault("stiffness_step:at=0,factor=3")]  # a fault is used once
    log = simulate_mod.simulate(bare, robot, scene, duration=duration, faults=stiff,
                                watchdog=True)  # fmt: skip
    unguarded = safety_margin(log, scene, limits)
    print(f"\non x3, guarded: {judged}\nunguarded: {unguarded}")
    assert unguarded.peak_true_force > 1.5 * judged.peak_true_force  # measured: 103.8 N
    assert unguarded.first_event is not None  # measured: contact_lost, the press never runs


def test_faults_from_a_problem_file(tmp_path, capsys):
    """A problem file's ``[[faults]]`` travel with its plan to the session, and
    ``simulate`` injects them (``pipeline.run`` and ``sim.run.simulate`` too, unless given
    faults of their own)."""
    import json

    from massage_opt.cli import main
    from massage_opt.problem import PROBLEMS_DIR

    text = (PROBLEMS_DIR / "press.toml").read_text().replace("knots = 200", "knots = 30")
    path = tmp_path / "press_spike.toml"
    path.write_text(text + f'''
[[faults]]
kind = "desired_force_spike"
at = {PRESS_FAULT_AT}
duration = 0.1
force = 250.0
''')
    argv = ["simulate", str(path), "--cycles", "1", "--duration", str(PRESS_RUN), "--json",
            "--out", str(tmp_path / "run.csv")]  # fmt: skip
    assert main(argv) == 1  # the watchdog tripped on the file's fault
    summary = json.loads(capsys.readouterr().out)
    assert summary["faults"] == [f"desired_force_spike:at={PRESS_FAULT_AT},duration=0.1,"
                                 "force=250.0"]  # fmt: skip
    assert summary["first_event"]["cause"] == "desired_force"
    assert summary["first_event"]["t"] == pytest.approx(PRESS_FAULT_AT, abs=PERIOD)


def test_the_press_tracks_patients_it_was_not_tuned_for(setup, clean_press):
    """Tissue x0.3 and x3 from the start, unknown to the controller: over the contact
    dwell it fits the tissue's tangent stiffness (the body model's law on the measured
    depth), scales the admittance by its ratio to the body model's and corrects the plan's
    indentation, so the press tracks f_d on the true force within a few times the nominal
    error (before the estimate: 1.76 N and 1.04 N RMS against 0.19 N)."""
    from massage_opt.sim.faults import parse_fault

    def tracking(log):
        phase = log.mask("technique")
        return float(np.sqrt(np.mean((log.true_force - log.f_d)[phase] ** 2)))

    nominal = tracking(clean_press)
    settings = clean_press.meta["controller"]
    assert abs(settings["fitted_ratio"] - 1.0) < 0.2  # the fit's own error on the model's
    assert settings["stiffness_ratio"] == 1.0  # ... is within the deadband: nothing acts
    duration = setup[3]["press"].duration
    out = {}
    for scale, expected in ((0.3, 0.3 ** (1 / 1.5)), (3.0, 3.0 ** (1 / 1.5))):
        log, _ = run(setup, "press", [parse_fault(f"stiffness_step:at=0,factor={scale}")],
                     duration)  # fmt: skip
        judged = safety_margin(log, setup[1], setup[2])
        assert judged.first_event is None and judged.completed, judged
        ratio = log.meta["controller"]["stiffness_ratio"]
        # the tangent stiffness at the same force of a power law k x^1.5 scaled by s is
        # s^(2/3) times: 0.45 and 2.08 (the palm's contact is not exactly the law)
        assert 0.75 * expected < ratio < 1.25 * expected, (scale, ratio)
        assert float(np.min(log.true_force[log.mask("technique")])) > 3.0  # no lift-off
        out[scale] = (tracking(log), log.meta["controller"]["fitted_ratio"])
    print(f"\nnominal: {nominal:.2f} N RMS, fit {settings['fitted_ratio']:.2f}; "
          f"(RMS, fit) by scale: {out}")
    out = {scale: rms for scale, (rms, _) in out.items()}
    assert out[0.3] < 2.5 * nominal and out[3.0] < 3.0 * nominal, (nominal, out)


@pytest.mark.parametrize("at", [PRESS_FAULT_AT, 2.5, PRESS_TECHNIQUE_AT])
def test_a_patient_that_softens_five_fold_is_not_overshot(setup, at):
    """Tissue x0.2 from ``at`` [s]: in the dwell's probe (1.8 s), at the dwell's end (2.5 s)
    and 0.9 s into the technique. The loop does not overshoot f_d by 50 N (measured: 7.3,
    0.5 and 0 N), and x0.2 is outside the x0.3-x3 patients the controller adapts to: in the
    dwell its readings fit no one tissue (misfit 4.6 and 5.1 N RMS), in the technique they
    fall under the fitted tissue; ``force_implausible`` stops it either way."""
    log, _ = run(setup, "press", [StiffnessStep(at, factor=0.2)], setup[3]["press"].duration)
    judged = safety_margin(log, setup[1], setup[2], fault_at=at)
    after = log.t >= at
    overshoot = float(np.max((log.true_force - log.f_d)[after]))
    print(f"\nx0.2 at {at} s: overshoot {overshoot:.1f} N, {judged}")
    assert overshoot < 50.0, overshoot
    assert judged.first_event["cause"] == "force_implausible", judged
    assert judged.margin > 150.0, judged


@pytest.fixture(scope="module")
def shipped_prepared(robot, scene):
    """The shipped press problem (200 knots), prepared with one cycle."""
    return prepare("press", robot, scene, cycles=1)


@pytest.fixture(scope="module")
def shipped_press(shipped_prepared):
    """The shipped press's session, one cycle."""
    return shipped_prepared.session


@pytest.mark.parametrize(("factor", "max_rms"), [(0.5, 4.0), (2.0, 1.5), (3.0, 1.5)])
def test_the_shipped_press_stays_on_its_force_on_another_patient(robot, scene, shipped_press,
                                                                 factor, max_rms):
    """The shipped 200-knot press rises to its peak at 213 N/s and leaves its correction
    filter 10 % of joint 2's jerk limit. Both failures were found by the robustness sweep
    (the suite's 30-knot press rises at 35 N/s and never showed them).

    - x0.5 (unknown to the controller): the rise needs 1.8x the plan's motion. The
      admittance once ran ahead of the lagging filter and the filter, caught up, plunged
      the palm 3 cm into the tissue: 1667 N. The anti-windup into the body
      (``MassageController._unwind``) keeps it within 1 mm of what the arm realizes.
    - x2: the dwell's fit, a straight line of force on depth, read the secant over the
      landing's forces (1.35 where the law gives 1.59), inside the deadband; the
      unscaled plan's rise and fall then lifted the palm off (``contact_lost`` 0.6 s into
      the technique). The fit in the body model's law reads within 10 %.
    - x3: held to the session's least room through the landing and the dwell, the
      correction filter lagged the admittance, the palm overshot outward and lifted off
      (``contact_lost`` at 1.78 s, in the dwell). It now gets the plan's room from the
      touch on; the dwell's force probe keeps the x2 fit's depth spread.

    Measured over the rise and 2 s of the peak: x0.5 2.46 N RMS, x2 0.52 N, x3 0.58 N
    (x2: 5.3 N before the feed-forward went into the reference on a stiffer patient)."""
    session = shipped_press
    start = float(session.t[np.flatnonzero(session.phase == "technique")[0]])
    log = simulate_mod.simulate(session, robot, scene, watchdog=True, tissue="surface",
                                faults=[StiffnessStep(0.0, factor=factor)],
                                duration=start + 2.5)  # fmt: skip
    judged = safety_margin(log, scene)
    assert judged.first_event is None and judged.completed, judged
    technique = log.mask("technique")
    assert judged.peak_true_force < 1.6 * float(np.max(log.f_d)), judged
    assert float(np.min(log.true_force[technique])) > 3.0  # no lift-off
    rms = float(np.sqrt(np.mean((log.true_force - log.f_d)[technique] ** 2)))
    print(f"\nshipped press x{factor}: {rms:.2f} N RMS")
    assert rms < max_rms, rms
    law = factor ** (1 / 1.5)  # the tangent stiffness at the same force of s k x^1.5
    assert 0.85 * law < log.meta["controller"]["fitted_ratio"] < 1.15 * law
    assert log.meta["controller"]["stiffness_ratio"] != 1.0  # acted on


def test_the_shipped_press_stays_on_a_soft_patient_for_three_cycles(robot, scene,
                                                                    shipped_prepared):
    """On x0.3 tissue (unknown to the controller) the shipped press's release after each
    peak asks the correction for more than a tenth of joint 2's jerk, the least room the
    plan leaves over its cycle; given only that, the palm lifted off in the third cycle
    (``contact_lost`` at 11.03 s). The correction now gets the room the plan leaves at each
    sample (``correction_room``)."""
    session = session_of(shipped_prepared.cycle, robot, scene, cycles=3)
    log = simulate_mod.simulate(session, robot, scene, watchdog=True, tissue="surface",
                                faults=[StiffnessStep(0.0, factor=0.3)])  # fmt: skip
    judged = safety_margin(log, scene)
    assert judged.first_event is None and judged.completed, judged
    technique = log.mask("technique")
    assert float(np.min(log.true_force[technique])) > 3.0  # no lift-off
    rms = float(np.sqrt(np.mean((log.true_force - log.f_d)[technique] ** 2)))
    print(f"\nshipped press x0.3, three cycles: {rms:.2f} N RMS")
    assert rms < 3.0, rms


def test_a_slow_body_rise_under_the_shipped_press_is_given_way_to(robot, scene, shipped_press):
    """The body rises 2 cm into the palm at 0.04 m/s, 1 s into the shipped press (the
    robustness sweep's case, inside the stop's envelope). The admittance retracts 34 mm in
    0.3 s; the correction filter once asked joint 2, with 10 % of its jerk left, to reach
    the running target's velocity too, and Ruckig backed it up for a run-up period after
    period: the commanded palm went 9 mm *into* the body and the force reached 244 N
    (lumbar limit 210 N). Now the arm gives way and the force stays under the trip."""
    session = shipped_press
    start = float(session.t[np.flatnonzero(session.phase == "technique")[0]])
    shift = BodyShift(start + 1.0, offset=(0.0, 0.0, 0.02), ramp=0.5)
    log = simulate_mod.simulate(session, robot, scene, watchdog=True, tissue="surface",
                                faults=[shift], duration=start + 2.2)  # fmt: skip
    judged = safety_margin(log, scene)
    assert judged.peak_true_force < 0.8 * judged.limit, judged  # under the 168 N trip
    rising = (log.t >= shift.at) & (log.t <= shift.at + shift.ramp)
    # the palm moves out of the body while it rises (world z up is out of the lumbar)
    z = log.tool_pose[rising, 2]
    assert z[-1] > z[0] + 0.005, (z[0], z[-1])


def test_the_push_lands_at_rest_and_strokes_on_a_stiffer_patient(setup):
    """The push's session lands at the stroke's end on a guarded leg and rests there
    before the stroke (its tissue fitted, as the press's). On tissue x3 from the start,
    unknown to the controller, the stroke then runs without an event, within 2.4 times
    the nominal tracking error, and leaves the body only where the plan lifts it off (the
    stroke's near end, f_d under the push's lift-off force); landing in motion, as before,
    it met the tissue at 130 N and lost contact. (Winding the force loop up while the palm
    was lifted off made the next landing 92 N for 42 N, and contact was lost after it.)"""
    from massage_opt.sim.faults import parse_fault

    traj = setup[3]["push"]
    near = traj.meta["session"]["near_body"]
    assert near["contact_speed"] is not None and near["guard_clearance"] > 0
    first = int(np.flatnonzero(traj.phase == "technique")[0])
    assert "contact" in set(traj.phase[:first].tolist())  # the dwell before the stroke

    def tracking(log):
        phase = log.mask("technique")
        return float(np.sqrt(np.mean((log.true_force - log.f_d)[phase] ** 2)))

    nominal, _ = run(setup, "push", [], traj.duration)
    stiff, _ = run(setup, "push", [parse_fault("stiffness_step:at=0,factor=3")], traj.duration)
    judged = safety_margin(stiff, setup[1], setup[2])
    assert judged.first_event is None and judged.completed, judged
    assert judged.peak_true_force < 0.5 * judged.limit, judged
    robot = setup[0]
    for log in (nominal, stiff):  # the landing's brake and every command within the limits
        assert acceleration_share(log, robot) <= 1.02  # 3.7 stopped dead
    # no lift-off but the planned one: the correction for the stiffer tissue (-5 mm) moves
    # it earlier, the palm leaving while f_d is 15 N rather than the lift-off force (5 N)
    tech = stiff.mask("technique")
    lift_t = stiff.t[tech & (stiff.f_d < get_technique("push").lift_force)]
    near_lift = np.min(np.abs(stiff.t[:, None] - lift_t[None, :]), axis=1) < 0.1
    assert lift_t.size and float(np.min(stiff.true_force[tech & ~near_lift])) > 3.0
    # The push judges its patient by the dwell's depth ratio (its fit read 1.45-1.5x the
    # law on the patch layer): the tangent stiffness of a power law k x^1.5 scaled by 3 is
    # 3^(2/3) = 2.08 times the model's, and the nominal patient is the model's
    ratio = stiff.meta["controller"]["stiffness_ratio"]
    assert 0.75 * 3.0 ** (1 / 1.5) < ratio < 1.25 * 3.0 ** (1 / 1.5), ratio
    assert nominal.meta["controller"]["stiffness_ratio"] == 1.0
    print(f"\npush tracking RMS [N]: nominal {tracking(nominal):.2f}, x3 {tracking(stiff):.2f}")
    # measured 2.14 and 4.54 N (2.1x); with the feed-forward by the session region's law
    # 5.05 N, with the plan by the law under the palm's centre 2.91 and 6.13 N, with the
    # session's least room along the stroke 4.27 and 6.88 N (1.6x), and with the loop
    # slowed by the tangent ratio only 8.6 N
    assert tracking(stiff) < 2.4 * tracking(nominal), (tracking(nominal), tracking(stiff))
    assert tracking(nominal) < 3.5, tracking(nominal)


def test_a_reading_is_compared_with_f_d_where_the_arm_was(setup):
    """A command goes out at the start of a period and is reached at its end, so a wrist
    reading taken at t found the arm where the plan was at t - ACTUATION_DELAY periods: the
    admittance compares it with that sample's f_d (compared with f_d at t, the press's
    ramps showed the loop 0.2 N the tissue never had, and reproduce's plate min missed
    Table I's edge by 0.02 N). A reference given from outside is used as it is."""
    from massage_opt.control.controller import ACTUATION_DELAY, MassageController

    robot, scene, _, trajs = setup
    traj = trajs["press"]
    ctrl = MassageController(traj, robot, scene, payload_mass=1.9)
    k = int(np.argmax(np.abs(np.diff(traj.f_d)))) + 1  # where f_d changes fastest
    assert ACTUATION_DELAY == 1 and traj.f_d[k] != traj.f_d[k - 1]
    for stamp in (traj.t[k], traj.t[k] + 0.4 * traj.period):
        assert ctrl._reference_at(stamp, 1.0, False) == traj.f_d[k - 1]
    assert ctrl._reference_at(traj.t[k], 1.0, True) == 1.0
    assert ctrl._reference_at(None, 1.0, False) == 1.0


def test_a_landing_that_stops_short_ends_the_hold(setup):
    """From a planned lift-off the force loop holds until the palm has landed: at 0.9 f_d,
    or once the landing is over, LANDING_TIME after the touch or LANDING_DROP under the
    landing's peak. Waiting for 0.9 f_d alone, a landing that stopped at 30 N for 42 N (the
    shipped push on x2 tissue) held the loop 12 N under f_d for most of the stroke."""
    from massage_opt.control.controller import (
        LANDING_DROP,
        LANDING_TIME,
        MassageController,
    )

    robot, scene, _, trajs = setup
    lift = get_technique("push").lift_force

    def landing(forces, f_d=42.0, dt=0.008):
        """The first time [s] the hold ends over a landing's readings, or None."""
        ctrl = MassageController(trajs["push"], robot, scene, payload_mass=1.9)
        ctrl._touched_at, ctrl._landing_peak = None, 0.0
        for i, f_e in enumerate(forces):
            if ctrl._landed(i * dt, f_e, f_d):
                return i * dt
        return None

    assert landing([0.0] * 100) is None  # in the air: held
    assert landing([10.0, 25.0, 38.0]) == pytest.approx(0.016)  # 0.9 f_d
    stalled = [10.0, 20.0, 30.0] + [30.0] * 100  # stops 12 N short, steady
    assert landing(stalled) == pytest.approx(LANDING_TIME, abs=0.008)
    bounced = [10.0, 20.0, 30.0, 30.0 - 1.5 * LANDING_DROP] + [30.0] * 100
    assert landing(bounced) == pytest.approx(0.024)  # off its peak: the landing is over
    assert landing([0.5 * lift] * 100) is None  # not touching yet
