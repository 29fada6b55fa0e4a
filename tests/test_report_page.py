"""The reproduce page and the 3D replays as files: the page is rebuilt from ``report.json``
alone, the replay refuses bad input with one line, and ``massage-opt replay`` writes one
for a saved run log. (They are opened in a browser in ``test_browser.py``.)"""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pinocchio as pin
import pytest

from massage_opt.analysis.page import read_report, write_page
from massage_opt.analysis.replay import replay_run
from massage_opt.cli import main
from massage_opt.errors import FileFormatError, InvalidInput, OutputError
from massage_opt.model.body import default_scene
from massage_opt.model.robot import load_robot

pytestmark = pytest.mark.xdist_group("tiny-reproduce")  # the one quick reproduce (conftest)


def test_the_page_is_rebuilt_from_report_json_alone(tiny, tmp_path):
    _, folder, _ = tiny
    report = read_report(folder / "report.json")
    assert report["files"]["page"] == "index.html"
    assert report["files"]["press_replay"] == "press_replay.html"
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    (copy / "index.html").unlink()
    write_page(copy)
    assert (copy / "index.html").read_text() == (folder / "index.html").read_text()
    page = (folder / "index.html").read_text()
    assert "data:image/png;base64," in page and 'href="press_replay.html"' in page
    assert "http://" not in page and "https://" not in page  # nothing fetched from a network


def test_a_replay_is_self_contained(tiny):
    _, folder, _ = tiny
    text = (folder / "press_replay.html").read_text()
    assert "MeshCat.Viewer" in text and "handle_command_bytearray" in text
    assert "<script src=" not in text and "fetch(" not in text.split("MeshCat.Viewer")[-1]


def test_bad_input_is_refused_with_one_line(tiny, tmp_path):
    result, folder, _ = tiny
    log = result.logs["press"]
    with pytest.raises(InvalidInput, match="a run log, or one per arm"):
        replay_run({}, tmp_path / "r.html")
    with pytest.raises(OutputError, match=r"\.html"):
        replay_run(log, tmp_path / "r.png")
    with pytest.raises(InvalidInput, match="fps"):
        replay_run(log, tmp_path / "r.html", fps=0.0)
    short = dataclasses.replace(log, t=log.t[:1], q=log.q[:1])
    with pytest.raises(InvalidInput, match="2 rows or more"):
        replay_run(short, tmp_path / "r.html")
    bad = dataclasses.replace(log, meta={**log.meta, "base": [0.0, 1.0]})
    with pytest.raises(InvalidInput, match="quaternion"):
        replay_run(bad, tmp_path / "r.html")
    assert not list(tmp_path.iterdir())  # nothing half-written
    (tmp_path / "x").write_text("{}")
    with pytest.raises(FileFormatError, match="not a report"):
        write_page(tmp_path, read_report(tmp_path / "x"))


def test_the_cli_replays_a_saved_run_log(tiny, tmp_path, capsys):
    result, folder, _ = tiny
    out = tmp_path / "press.html"
    assert main(["replay", str(folder / "press_run.csv"), "--out", str(out), "--fps", "5"]) == 0
    line = capsys.readouterr().out
    assert "frames" in line and str(out) in line and out.stat().st_size > 500_000
    duration = float(result.logs["press"].t[-1] - result.logs["press"].t[0])
    frames = int(line.split(" frames")[0].split()[-1])
    assert frames == pytest.approx(duration * 5, abs=1.5)
    (tmp_path / "not_a_log.csv").write_text("a,b\n1,2\n")
    assert main(["replay", str(tmp_path / "not_a_log.csv")]) == 2
    assert "error" in capsys.readouterr().err
    assert np.all(np.isfinite(result.logs["press"].true_force))


def test_every_key_of_the_report_is_in_its_schema(tiny):
    """docs/report_schema.md names each key a run writes (top level, per technique, per
    plan) and the report says the schema's version."""
    from pathlib import Path

    from massage_opt.reproduce import REPORT_VERSION

    _, folder, _ = tiny
    schema = (Path(__file__).resolve().parent.parent / "docs" / "report_schema.md").read_text()
    report = read_report(folder / "report.json")
    assert report["version"] == REPORT_VERSION and f"`{REPORT_VERSION}`" in schema
    entry = report["techniques"]["press"]
    keys = [*report, *entry, *entry["tracking"]["plate"], *report["plans"]["press"]]
    missing = sorted({k for k in keys if f"`{k}" not in schema})
    assert missing == [], missing


def test_the_replay_keyframes_are_meshcats_own(tiny):
    """The replay sets each visual's and the arrow's keyframes on the animation's clips at
    once; they are the ones ``viz.display`` into meshcat's ``anim.at_frame`` writes (the
    way the replay made them before, frame by frame): the same clips in the same order,
    the same tracks and keys, the values within 1e-12 (meshcat takes a quaternion from a
    4x4 eigendecomposition, the replay from Pinocchio's)."""
    import meshcat
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

    from massage_opt.analysis import replay as rp

    result, _, _ = tiny
    log = result.logs["press"]
    robot = load_robot()
    scene = default_scene(robot)
    track = rp._Track("arm", robot, scene.robot_base, np.asarray(log.t), np.asarray(log.q),
                      np.asarray(log.tool_pose)[:, :3], np.asarray(log.true_force))  # fmt: skip
    rows = np.arange(0, len(log.t), 37)
    lowered = []
    for fast in (True, False):
        vis = meshcat.Visualizer(window=rp._SceneRecorder())
        geometry = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path),
                                         pin.GeometryType.VISUAL,
                                         package_dirs=[str(robot.urdf_path.parent)])  # fmt: skip
        viz = MeshcatVisualizer(robot.model, None, geometry)
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName="arm")
        anim = Animation(default_framerate=25.0)
        if fast:
            rp._animate(anim, vis, viz, track, rows)
            rp._animate_arrow(anim, vis["arm_force"], scene, track, rows)
        else:  # meshcat's frames, as the replay wrote them before
            for k, i in enumerate(rows):
                with anim.at_frame(vis, k) as frame:
                    viz.viewer = frame
                    viz.display(track.q[i])
                    tool = track.tool[i]
                    inward = -scene.surface_normal(float(tool[0]), float(tool[1]))
                    length = max(float(track.force[i]), 0.0) * rp.FORCE_SCALE
                    frame["arm_force"].set_transform(
                        rp._translation(tool + inward * length / 2) @ rp._rotation_y_to(inward))
                    frame["arm_force"].set_property("scale", "vector3",
                                                    [1.0, max(length, 1e-4), 1.0])  # fmt: skip
        lowered.append(anim.lower())
    fast, slow = lowered
    assert [c["path"] for c in fast] == [c["path"] for c in slow]
    assert len(fast) == len(geometry.geometryObjects) + 1  # every visual, then the arrow
    assert fast[-1]["path"] == "/meshcat/arm_force"
    for a, b in zip(fast, slow, strict=True):
        assert a["clip"]["fps"] == b["clip"]["fps"]
        for ta, tb in zip(a["clip"]["tracks"], b["clip"]["tracks"], strict=True):
            assert (ta["name"], ta["type"]) == (tb["name"], tb["type"])
            assert [k["time"] for k in ta["keys"]] == [k["time"] for k in tb["keys"]]
            va = np.array([k["value"] for k in ta["keys"]])
            vb = np.array([k["value"] for k in tb["keys"]])
            assert va.shape == vb.shape == (len(rows), 4 if ta["type"] == "quaternion" else 3)
            np.testing.assert_allclose(va, vb, rtol=0, atol=1e-12)
