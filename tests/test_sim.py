"""PyBullet execution: the tissue law, the sensors, each technique end to end under the
controller, a stiffness step mid-press, and a tiny reproduce run. Short simulated times."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from massage_opt.control.correction import CORRECTIONS
from massage_opt.errors import InvalidInput, UnknownName
from massage_opt.model.body import default_scene
from massage_opt.sim.sensors import ForcePlate, WristSensor
from massage_opt.sim.tissue import TissueLayer
from massage_opt.techniques import get_technique

pb = pytest.importorskip("pybullet")


# ----------------------------------------------------------------------- tissue + probe


def _probe(client, position, shape):
    """A position-controlled probe on a vertical prismatic joint (a stand-in tool)."""
    if shape == "sphere":
        col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.02, physicsClientId=client)
        half = 0.02
    else:  # a flat 9 x 10 cm pad, like the palm
        col = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[0.045, 0.05, 0.0125], physicsClientId=client
        )
        half = 0.0125
    body = pb.createMultiBody(
        0,
        -1,
        -1,
        list(position + np.array([0, 0, half])),
        linkMasses=[1.0],
        linkCollisionShapeIndices=[col],
        linkVisualShapeIndices=[-1],
        linkPositions=[[0, 0, 0]],
        linkOrientations=[[0, 0, 0, 1]],
        linkInertialFramePositions=[[0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1]],
        linkParentIndices=[0],
        linkJointTypes=[pb.JOINT_PRISMATIC],
        linkJointAxis=[[0, 0, -1]],
        physicsClientId=client,
    )
    return body


def _press(client, layer, probe, depth, steps=800):
    for k in range(steps):
        target = min(depth, depth * k / 400)
        pb.setJointMotorControl2(
            probe,
            0,
            pb.POSITION_CONTROL,
            targetPosition=target,
            force=5000,
            positionGain=0.5,
            physicsClientId=client,
        )
        layer.step()
        pb.stepSimulation(physicsClientId=client)
    contacts = pb.getContactPoints(probe, layer.body, physicsClientId=client)
    return sum(c[9] * c[7][2] for c in contacts)


@pytest.fixture
def client():
    cid = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    pb.setTimeStep(0.001, physicsClientId=cid)
    yield cid
    pb.disconnect(cid)


@pytest.mark.parametrize("shape", ["sphere", "pad"])
def test_tissue_reproduces_region_law(client, shape):
    scene = default_scene()
    layer = TissueLayer(client, scene, (0.36, 0.52), (-0.03, 0.13), patch_size=0.03)
    assert set(layer.regions) == {"lumbar"}
    centre = layer.centres[np.argmin(np.linalg.norm(layer.centres[:, :2] - [0.44, 0.05], axis=1))]
    probe = _probe(client, centre, shape)
    tissue = scene.regions[layer.regions[0]].tissue
    for depth in (0.006, 0.015, 0.021):  # up to ~110 N: beyond the expert table's 82 N
        contact = _press(client, layer, probe, depth)  # normal on the tissue, towards the probe
        x = layer.state.depth.max()
        law = tissue.force(x)
        assert layer.plate_force == pytest.approx(law, rel=1e-3)  # the plate is the law
        # and the tool feels it (the caps' tilted normals take a few % sideways)
        assert contact == pytest.approx(law, rel=0.05)
        assert np.all(np.isfinite(layer.state.force))
    # steady hold: no chatter
    forces = []
    for _ in range(200):
        layer.step()
        pb.stepSimulation(physicsClientId=client)
        forces.append(layer.plate_force)
    assert np.std(forces) < 0.01 * np.mean(forces)


def test_a_patch_layer_beyond_pybullets_links_is_refused(client):
    """PyBullet keeps at most 127 links of a body and drops the rest silently: a grid
    finer than that is refused with one line that names a spacing which fits, and builds
    nothing; the spacing it names does fit."""
    scene = default_scene()
    with pytest.raises(InvalidInput) as info:
        TissueLayer(client, scene, (0.3, 0.6), (-0.1, 0.2), patch_size=0.02)
    message = str(info.value)
    assert "at most 127 patches" in message and "\n" not in message
    assert pb.getNumBodies(physicsClientId=client) == 0
    wider = float(message.split("about ")[1].split(" m")[0])
    layer = TissueLayer(client, scene, (0.3, 0.6), (-0.1, 0.2), patch_size=wider + 1e-3)
    assert 100 < layer.n <= 127 and pb.getNumJoints(layer.body, physicsClientId=client) == layer.n


def test_region_stiffness_factor_scales_force(client):
    scene = default_scene()
    layer = TissueLayer(client, scene, (0.36, 0.52), (-0.03, 0.13), patch_size=0.03)
    probe = _probe(client, layer.centres[4], "sphere")
    _press(client, layer, probe, 0.01)
    base = layer.plate_force
    for region in scene.regions:
        layer.set_region_stiffness(region, 2.0)
    _press(client, layer, probe, 0.01, steps=400)
    assert layer.plate_force > 1.3 * base  # stiffer tissue pushes back harder at ~same depth
    with pytest.raises(UnknownName):
        layer.set_region_stiffness("nowhere", 2.0)


# ----------------------------------------------------------------------------- sensors


def test_wrist_sensor_rate_noise_range_resolution_and_faults():
    s = WristSensor(seed=3)
    rot = np.eye(3)
    for k in range(50):  # 50 ms out of contact: bias samples
        s.update(k * 0.001, np.array([0.0, 0.0, -18.5]), rot)
    s.calibrate()
    stamps, values = [], []
    for k in range(50, 150):
        sample = s.update(k * 0.001, np.array([0.0, 0.0, 10.0 - 18.5]), rot)
        stamps.append(sample.stamp)
        values.append(sample.force[2])
    assert np.allclose(np.diff(sorted(set(stamps))), 0.01, atol=1e-6)  # 100 Hz, held
    assert abs(np.mean(values) - 10.0) < 0.1 and 0.02 < np.std(values) < 0.3  # 0.1 N noise
    steps = (np.array(values) - values[0]) / 0.01  # the stream is quantized before the bias
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    big = s.update(0.2, np.array([0.0, 0.0, 500.0]), rot)
    assert big.saturated and big.force[2] <= 300.0 + 18.5 + 0.2  # range minus the bias
    s.dropout(True)
    held = s.update(0.3, np.zeros(3), rot)
    assert held.stamp == big.stamp  # no new sample: the stamp stops
    s.dropout(False)
    s.freeze(True)
    a = s.update(0.4, np.zeros(3), rot)
    b = s.update(0.5, np.ones(3), rot)
    assert b.stamp > a.stamp and np.array_equal(a.force, b.force)


def test_force_plate_averages_and_faults():
    plate = ForcePlate()
    for f in (1.0, 2.0, 3.0):
        plate.accumulate(f)
    assert plate.read(0.008) == pytest.approx(2.0)
    plate.freeze(True)
    plate.accumulate(10.0)
    assert plate.read(0.016) == pytest.approx(2.0) and plate.stamp == 0.016


# ----------------------------------------------------------------- techniques end to end


@pytest.fixture(scope="module")
def runs(robot, scene, prepared):
    """(robot, scene, technique -> its plan's cycle), from the suite's shared plans."""
    return robot, scene, {name: prepared[name].cycle for name in prepared}


def _run(runs, name, cycles=1, **kw):
    from massage_opt.pipeline import session_of
    from massage_opt.sim.run import simulate

    robot, scene, cycle = runs
    return simulate(session_of(cycle[name], robot, scene, cycles=cycles), robot, scene, **kw)


def _contact(log):
    return log.mask("technique") & (log.f_d > 0)


def test_press_tracks_desired_force(runs):
    log = _run(runs, "press", cycles=1, duration=5.0)
    assert np.all(np.isfinite(log.q)) and np.all(np.isfinite(log.plate_force))
    # the contact is settled during the rest before the technique (phase "contact")
    m = _contact(log) & (log.t > log.t[_contact(log)][0] + 0.5)
    assert m.sum() > 100
    err = log.plate_force[m] - log.f_d[m]
    assert np.sqrt(np.mean(err**2)) < 1.5  # [N] after settling
    assert log.plate_force.max() < runs[1].regions["lumbar"].max_force
    # the wrist channel sees the same force as the plate (sensor model, bias, payload)
    assert np.abs(log.wrist_force[m] - log.plate_force[m]).mean() < 1.0
    # what the commands asked of the arm is judged after the run, from the log's commands
    from massage_opt.safety import command_use

    use = log.meta["command_use"]
    again = command_use(log.q_command, log.meta["period"], runs[0].limits, log.t)
    assert use == again.to_dict() and use["samples"] == len(log.t)
    assert use["velocity"] <= 1.0  # the watchdog's one-period check holds it
    # the guarded touch's brake and the correction share the limits: within the room's
    # floor over them (it asked joint 4 for 1.75 times its jerk limit)
    assert use["ok"] and use["jerk"] <= 1.1 + 1e-6, use


class _RegionRecorder:
    """The default watchdog, recording the region it is given each period."""

    def __init__(self, robot, scene, plan):
        from massage_opt.safety import default_watchdog

        self.inner = default_watchdog(robot, scene, plan)
        self.regions = []

    def check(self, inp):
        self.regions.append(inp.region)
        return self.inner.check(inp)

    @property
    def tripped(self):
        return self.inner.tripped

    def __getattr__(self, name):  # the watchdog's settings (tare_tolerance, ...)
        return getattr(self.inner, name)


def test_push_strokes_along_the_body_in_contact(runs):
    robot, scene, p = runs
    watchdog = _RegionRecorder(robot, scene, p["push"])
    log = _run(runs, "push", cycles=1, watchdog=watchdog)
    # the watchdog judges the region under the tool: the stroke crosses into the hip
    assert {"lumbar", "hip"} <= set(watchdog.regions)
    assert not [e for e in log.events if e["kind"] == "safety"]
    tech = log.mask("technique")
    assert np.ptp(log.tool_pose[tech, 0]) > 0.15  # a ~20 cm stroke
    # the palm lifts off at the stroke's near end, where it is at rest along the body (the
    # plan raises it where f_d is under the push's lift-off force), and only there
    target = scene.targets[p["push"].info.target].position
    lift = tech & (log.f_d < get_technique("push").lift_force)
    assert lift.any() and log.plate_force[lift].min() < 0.5
    assert np.all(np.abs(log.tool_pose[lift, 0] - (target[0] - 0.10)) < 0.01)
    pressing = tech & (log.f_d > 15.0)
    assert log.plate_force[pressing].min() > 5.0
    c = _contact(log)
    assert abs(log.plate_force[c].mean() - log.f_d[c].mean()) < 0.3 * log.f_d[c].mean()


def test_vibrate_holds_on_the_point_and_vibrates_with_the_envelope(runs):
    """The hand stays on the acupoint for the whole technique (the expert's vibrate never
    drops below 14 N), the module switches on once, at the technique's start, on target,
    and its stroke follows the profile's envelope: the plate's kurtosis is a modulated
    oscillation's, not a sine's (-1.5)."""
    from massage_opt.analysis.features import features

    log = _run(runs, "vibrate", cycles=3, watchdog=True)
    assert not [e for e in log.events if e["kind"] == "safety"]
    on = [e for e in log.events if e["cause"] == "vibration_on"]
    off = [e["t"] for e in log.events if e["cause"] == "vibration_off"]
    assert len(on) == 1 and len(off) == 1
    assert on[0]["values"]["force"] >= 0.9 * on[0]["values"]["f_d"]
    tech = log.mask("technique")
    assert on[0]["t"] - log.t[tech][0] < 0.1  # from the technique's start
    vib = log.vibration & tech
    settled = vib & (log.t > on[0]["t"] + 1.0)
    assert log.plate_force[settled].min() > 10.0  # on the body throughout
    feats = features(log.plate_force, log.rate, mask=settled)
    assert feats.frequency == pytest.approx(7.49, rel=0.02)
    assert feats.kurtosis > -1.0  # modulated (the fitted profile: -0.08)
    # switching on fades the head in and switching off fades it out: no knock on the
    # wrist channel either way (a start at full stroke read 17 N off in one sample)
    for at in (on[0]["t"], off[0]):
        m = (log.t > at - 0.05) & (log.t < at + 0.25)
        assert np.abs(log.wrist_force[m] - log.plate_force[m]).max() < 4.0, at  # [N]


def test_beat_runs_in_position_mode_with_strike_correction(runs):
    log = _run(runs, "beat", cycles=3)
    strikes = log.meta["beat_strikes"]
    assert len(strikes) >= 2
    assert np.all(log.phi == 0.0)  # position mode: no admittance
    peaks = [s["measured_peak"] for s in strikes]
    assert min(peaks) > 0.5 * strikes[0]["desired_peak"]  # the fist reaches the body
    assert log.plate_force.max() < runs[1].regions["lumbar"].max_force


class _Tense:
    """The patient tenses: every region 2x stiffer from ``at`` [s]."""

    def __init__(self, at):
        self.at = at

    def apply(self, world, t):
        if t >= self.at:
            for region in world.scene.regions:
                world.set_region_stiffness(region, 2.0)


def test_stiffness_step_mid_press_bounded_and_recovers(runs):
    from massage_opt.pipeline import session_of

    robot, scene, cycle = runs
    session = session_of(cycle["press"], robot, scene, cycles=1)
    start = float(session.t[session.phase_mask("technique")][0])
    step = start + 1.0
    log = _run(runs, "press", cycles=1, duration=step + 2.0, faults=[_Tense(step)])
    after = log.t >= step
    m = after & _contact(log)
    assert log.plate_force[m].max() < 2.5 * log.f_d[m].max()  # k doubles at a fixed depth: 2x
    late = m & (log.t > step + 1.0)
    assert np.abs(log.plate_force[late] - log.f_d[late]).max() < 0.1 * log.f_d[late].mean() + 1.0


# ---------------------------------------------------------------------------- reproduce


# the tests of the one sequential run (conftest.tiny) share a pytest-xdist worker
@pytest.mark.xdist_group("tiny-reproduce")
def test_tiny_reproduce_writes_valid_report(tiny):
    result, tmp_path, lines = tiny
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["synthetic"] is True and report["total"] == 7
    cells = report["techniques"]["press"]["expert"]["cells"]
    assert len(cells) == 7 and all(isinstance(c["passed"], bool) for c in cells)
    assert all(
        c["feature"] in report["techniques"]["press"]["reasons"] for c in cells if not c["passed"]
    )
    track = report["techniques"]["press"]["tracking"]["plate"]
    assert math.isfinite(track["rms"]) and track["rms"] >= 0
    assert (tmp_path / "press_run.csv").exists() and (tmp_path / "table.txt").exists()
    assert "paper robot" in result.evaluation.table() and any("simulating" in s for s in lines)
    assert report["paper_score"] == result.evaluation.paper_score
    # the run is under the safety watchdog and the default press trips nothing
    assert report["watchdog"] is True
    assert report["safety_events_total"] == 0
    assert report["techniques"]["press"]["safety_events"] == []
    assert "[press] safety events: 0" in lines
    assert "safety events (watchdog on" in (tmp_path / "table.txt").read_text()
    # its margin is the true tissue force's, against the lumbar region's 210 N
    margin = report["techniques"]["press"]["safety_margin"]
    peak = float(np.max(result.logs["press"].true_force))
    assert margin["peak_true_force"] == pytest.approx(peak) and margin["completed"] is True
    assert margin["limit"] == 210.0 and margin["margin"] == pytest.approx(210.0 - peak)
    assert any(line.startswith("[press] peak true force") for line in lines)


@pytest.mark.xdist_group("tiny-reproduce")
def test_parallel_reproduce_is_the_sequential_one(tiny, tmp_path):
    """Two techniques in two spawned worker processes: the press's run is, sample for
    sample, the one this process made (every stage is deterministic), the workers'
    progress lines come through, and each worker wrote its technique's files."""
    from massage_opt.reproduce import reproduce

    lines: list[str] = []
    result = reproduce(tmp_path, quick=True, techniques=("press", "vibrate"),
                       progress=lines.append, jobs=2, tissue="surface")  # fmt: skip
    roles = {role for role in result.files if role.startswith("press_")}
    assert roles == {role for role in tiny[0].files if role.startswith("press_")}
    assert roles >= {"press_run", "press_figure", "press_joints", "press_replay"}
    assert all(result.files[role].is_file() for role in roles)
    assert "[vibrate] writing its figures and 3D replay" in lines
    assert list(result.logs) == ["press", "vibrate"]
    assert any(line.startswith("[vibrate] simulating") for line in lines)
    here, there = tiny[0].logs["press"], result.logs["press"]
    assert here.meta["tissue"] == there.meta["tissue"] == "surface"
    for column in ("t", "q", "plate_force", "wrist_force", "f_d"):
        assert np.array_equal(getattr(here, column), getattr(there, column)), column
    report = json.loads((tmp_path / "report.json").read_text())
    assert set(report["techniques"]) == {"press", "vibrate"}
    sequential = json.loads((tiny[1] / "report.json").read_text())["techniques"]["press"]
    parallel = report["techniques"]["press"]
    for entry in (sequential, parallel):
        entry.pop("meta")  # the run's wall time and real-time factor differ
    assert parallel == sequential


def test_the_schedule_splits_the_two_arm_beat_into_tasks(monkeypatch):
    """reproduce's tasks: every plan first (the beat's, the costliest, before the
    others), then the runs and the beat's strike corrections, the longest first; a
    two-arm beat's corrections are tasks of their own, joined into its run's report entry
    (each correction once, in the registry's order, their wall times summed)."""
    from massage_opt import reproduce as rp

    order: list[tuple[str, str]] = []

    def plan(name, robot, scene, **_):
        order.append(("plan", name))
        return rp._Planned(name, None, None, None, "a station" if name == "beat" else None,
                           {"plan": 0.0}, False)  # fmt: skip

    def run(planned, robot, scene, **_):
        order.append(("run", planned.name))
        return rp._TechniqueRun(planned.name, None, {}, [])

    def correction(planned, name, robot, scene, **_):
        order.append(("correction", name))
        return {"score": 1, "total": 7, "strikes": [0.1], "wall_time": 2.0,
                "peak_error": {"mean": 0.5, "mean_abs": 0.5}}  # fmt: skip

    monkeypatch.setattr(rp, "_TASKS", {"plan": plan, "run": run, "correction": correction})
    lines: list[str] = []
    done = rp._schedule(("press", "beat", "vibrate"), None, None, {}, 1, lines.append)
    assert list(done) == ["press", "beat", "vibrate"]
    assert order[:3] == [("plan", "beat"), ("plan", "press"), ("plan", "vibrate")]
    runs = [name for kind, name in order[3:] if kind == "run"]
    assert runs == ["beat", "press", "vibrate"]  # 12, 8.5 then 8 s: the longest first
    assert sorted(n for kind, n in order if kind == "correction") == sorted(CORRECTIONS)
    corrections = done["beat"].corrections
    assert list(corrections)[: len(CORRECTIONS)] == list(CORRECTIONS)
    assert corrections["wall_time"] == 2.0 * len(CORRECTIONS)
    assert done["press"].corrections is None
    assert lines == [f"{corrections['line']}; {corrections['wall_time']:.0f} s added"]


class _Stiffness:
    """Every region ``factor`` x its default stiffness from the start (a patient the
    controller was not tuned for)."""

    def __init__(self, factor):
        self.factor = factor
        self.done = False

    def apply(self, world, t):
        if not self.done:
            for region in world.scene.regions:
                world.set_region_stiffness(region, self.factor)
            self.done = True


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0])
def test_admittance_converges_to_constant_force_on_untuned_tissue(runs, factor):
    """A hold at a constant 25 N on 0.5x, 1x and 2x the default tissue: within 1 N after
    1.6 s of contact (measured 1.39 / 1.02 / 0.62 s), RMS < 0.6 N after that, and the peak
    stays well below the region's ISO/TS 15066 limit."""

    robot, scene, cycles = runs
    cycle = cycles["vibrate"]  # approach and hold
    target = 25.0
    hold = dataclasses.replace(
        cycle,
        f_d=np.where(cycle.f_d > 0, target, 0.0),
        info=dataclasses.replace(cycle.info, technique="press"),  # vibration module off
    )
    from massage_opt.pipeline import session_of
    from massage_opt.sim.run import simulate

    log = simulate(session_of(hold, robot, scene, cycles=1), robot, scene,
                   faults=[_Stiffness(factor)])  # fmt: skip
    # from the first contact: the rest before the technique (phase "contact") included
    contact = log.f_d > 0
    t_contact = log.t[contact][0]
    settled = contact & (log.t > t_contact + 1.6)
    assert settled.sum() > 50
    err = log.plate_force[settled] - target
    assert np.abs(err).max() < 1.0
    assert np.sqrt(np.mean(err**2)) < 0.6
    region = scene.regions[log.info.region]
    assert log.plate_force.max() < min(1.5 * target, region.max_force)

