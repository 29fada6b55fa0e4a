"""A 3D replay of a run or a plan: the arm(s), the massage hand and the mannequin moving
through it, with the contact force as an arrow, in Meshcat's viewer (three.js) driven by
Pinocchio's ``MeshcatVisualizer``, written as one self-contained HTML file.

Meshcat keeps its scene in a server process (ZMQ and websockets) and exports it with
``Visualizer.static_html()``. Here the scene is recorded in memory by :class:`_SceneRecorder`,
a stand-in for meshcat's ``ViewerWindow`` that keeps the scene tree the server keeps and
writes the page the server's export writes (three.js inline, each drawing command a
``data:`` URL): a replay needs no server, no port and no network, and opens from its
folder. The animation plays with Meshcat's own controls (Animations: play, pause, the time
slider).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pinocchio as pin

from massage_opt._io import check_output, write_text_atomic
from massage_opt.errors import InvalidInput
from massage_opt.model.body import Scene, default_scene, grid_quads
from massage_opt.model.kinematics import frame_pose
from massage_opt.model.robot import Robot, load_robot
from massage_opt.ocp.solve import sample_solution
from massage_opt.planner.plan import Plan
from massage_opt.sim.log import RunLog
from massage_opt.sim.world import PEDESTAL_RADIUS

#: Frames per second of a replay (fewer for a long run: at most :data:`MAX_FRAMES`).
DEFAULT_FPS = 25.0

#: Most frames a replay holds (its file grows by about 3 kB per frame and arm).
MAX_FRAMES = 1500

#: Length of the force arrow per newton [m/N]: 50 N draws 10 cm.
FORCE_SCALE = 0.002

_ARROW_RADIUS = 0.006  # [m]
_SKIN_RESOLUTION = 0.02  # [m]
_COLOURS = {"table": 0x9A9AA6, "skin": 0xE3B591, "pedestal": 0x5A5A66, "force": 0xD62728}


@dataclass(frozen=True)
class Replay:
    """A written replay.

    Attributes:
        path: The HTML file.
        frames: Animation frames.
        fps: Frames per second of the animation [1/s] (real time: one second of the run
            plays in one second).
        duration: Time shown [s].
        arms: The arms shown, by name.
        peak_force: Largest contact force the arrow shows [N].
        source: ``"run"`` (the simulated, true tissue force) or ``"plan"`` (the desired
            force f_d).
        size: File size [bytes].
    """

    path: Path
    frames: int
    fps: float
    duration: float
    arms: tuple[str, ...]
    peak_force: float
    source: str
    size: int


@dataclass(frozen=True)
class _Track:
    """One arm's motion: joint positions and the contact force at the tool, sampled at
    times ``t`` [s]."""

    name: str
    robot: Robot
    base: pin.SE3
    t: np.ndarray
    q: np.ndarray
    tool: np.ndarray  # (K, 3) [m], world
    force: np.ndarray  # (K,) [N]


def replay_run(
    logs: RunLog | Mapping[str, RunLog],
    out: str | os.PathLike[str],
    *,
    robot: Robot | None = None,
    scene: Scene | None = None,
    fps: float = DEFAULT_FPS,
    title: str | None = None,
) -> Replay:
    """Write the 3D replay of a simulated (or recorded) run to ``out`` (``.html``).

    Args:
        logs: A run log, or one per arm of a station run (``{"left": log, "right": log}``);
            each arm stands where its log's ``meta["base"]`` says (the scene's robot base
            for a log without one).
        out: The HTML file to write (atomically).
        robot: The arm model (default: the log's robot, else the Zu7).
        scene: The patient scene (default :func:`default_scene`).
        fps: Frames per second [1/s]; lowered for a long run to :data:`MAX_FRAMES` frames.
        title: The page's title (default: the technique and the arms).

    Raises:
        InvalidInput: No log, an empty log, or ``fps`` not positive.
        OutputError: ``out`` cannot be written or does not end in ``.html``.
    """
    runs = {str(logs.meta.get("arm") or "arm"): logs} if isinstance(logs, RunLog) else dict(logs)
    if not runs:
        raise InvalidInput("logs", logs, "a run log, or one per arm")
    check_output(out, suffixes={".html"})
    scene = default_scene() if scene is None else scene
    tracks = []
    for name, log in runs.items():
        if len(log.t) < 2:
            raise InvalidInput(
                f"run log {name!r}", f"{len(log.t)} rows", "a run of 2 rows or more"
            )
        arm_robot = robot if robot is not None else _robot_of(log)
        tracks.append(
            _Track(
                name,
                arm_robot,
                _base_of(log, scene),
                np.asarray(log.t),
                np.asarray(log.q),
                np.asarray(log.tool_pose)[:, :3],
                np.nan_to_num(np.asarray(log.true_force)),
            )
        )
    first = next(iter(runs.values()))
    what = first.technique or "run"
    caption = title or f"Simulated {what} ({', '.join(runs)}): synthetic data, PyBullet"
    return _write(
        tracks,
        scene,
        Path(out),
        fps,
        caption,
        "run",
        "arrow: the true tissue force, into the body along the skin normal",
    )


def replay_plan(
    plan: Plan,
    out: str | os.PathLike[str],
    *,
    robot: Robot | None = None,
    scene: Scene | None = None,
    cycles: int = 2,
    fps: float = DEFAULT_FPS,
) -> Replay:
    """Write the 3D view of a planned cycle, repeated ``cycles`` times, to ``out``
    (``.html``): the joint path between the knots as the OCP solved it (piecewise cubic),
    the arrow the desired force f_d (nothing is simulated).

    Raises:
        InvalidInput: ``cycles`` < 1 or ``fps`` not positive.
        OutputError: ``out`` cannot be written or does not end in ``.html``.
    """
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise InvalidInput("cycles", cycles, "an integer >= 1")
    check_output(out, suffixes={".html"})
    robot = load_robot(plan.info.robot or "zu7") if robot is None else robot
    scene = default_scene(robot) if scene is None else scene
    t, q, *_ = sample_solution(plan.solution, refine=4)
    t, q = t[:-1], q[:-1]  # the last sample is the next cycle's first
    period = plan.period
    t = np.concatenate([t + c * period for c in range(cycles)] + [[cycles * period]])
    q = np.concatenate([q] * cycles + [q[:1]])
    tool = np.array(
        [(scene.robot_base * frame_pose(robot, qi, plan.tool_frame)).translation for qi in q]
    )
    force = np.maximum(plan.f_d_at(np.mod(t, period)), 0.0)
    track = _Track("arm", robot, scene.robot_base, t, q, tool, force)
    caption = f"Plan: {plan.technique} at {plan.frequency:.3g} Hz, {cycles} cycles (not simulated)"
    return _write(
        [track],
        scene,
        Path(out),
        fps,
        caption,
        "plan",
        "arrow: the desired force f_d, into the body along the skin normal",
    )


def _robot_of(log: RunLog) -> Robot:
    name = log.info.robot if log.info is not None and log.info.robot else "zu7"
    return load_robot(name)


def _base_of(log: RunLog, scene: Scene) -> pin.SE3:
    """The arm's base from ``meta["base"]`` (x, y, z [m], quaternion x, y, z, w)."""
    base = log.meta.get("base")
    if base is None:
        return scene.robot_base
    values = np.asarray(base, dtype=float)
    if values.shape != (7,) or not np.all(np.isfinite(values)):
        raise InvalidInput("run log meta base", base, "x, y, z [m] and a quaternion x, y, z, w")
    return pin.XYZQUATToSE3(values)


def _frame_times(t: np.ndarray, fps: float) -> tuple[np.ndarray, float]:
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise InvalidInput("fps", fps, "frames per second > 0")
    span = float(t[-1] - t[0])
    fps = min(float(fps), (MAX_FRAMES - 1) / span) if span > 0 else float(fps)
    return t[0] + np.arange(int(span * fps) + 1) / fps, fps


def _write(
    tracks: list[_Track],
    scene: Scene,
    out: Path,
    fps: float,
    caption: str,
    source: str,
    legend: str,
) -> Replay:
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

    recorder = _SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    _draw_room(vis, mg, scene, tracks)
    frames, fps = _frame_times(tracks[0].t, fps)
    anim = Animation(default_framerate=fps)
    peak = 0.0
    for track in tracks:
        geometry = pin.buildGeomFromUrdf(
            track.robot.model,
            str(track.robot.urdf_path),
            pin.GeometryType.VISUAL,
            package_dirs=[str(track.robot.urdf_path.parent)],
        )
        viz = MeshcatVisualizer(track.robot.model, None, geometry)
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName=track.name)
        vis[track.name].set_transform(track.base.homogeneous)
        arrow = f"{track.name}_force"
        vis[arrow].set_object(
            mg.Cylinder(1.0, _ARROW_RADIUS), mg.MeshLambertMaterial(color=_COLOURS["force"])
        )
        rows = np.clip(np.searchsorted(track.t, frames), 0, len(track.t) - 1)
        _animate(anim, vis, viz, track, rows)
        _animate_arrow(anim, vis[arrow], scene, track, rows)
        viz.display(track.q[rows[0]])
        _place_arrow(vis[arrow], scene, track.tool[rows[0]], float(track.force[rows[0]]))
        peak = max(peak, float(np.max(track.force)))
    vis.set_animation(anim, play=False)
    _aim_camera(vis, scene)
    note = (
        f"{legend[0].upper()}{legend[1:]} ({FORCE_SCALE * 1000:.0f} mm per N; peak {peak:.1f} N). "
        "Animations (top right): play, pause, the time slider."
    )
    text = recorder.html(caption, note)
    write_text_atomic(out, text)
    return Replay(
        out,
        len(frames),
        fps,
        float(frames[-1] - frames[0]),
        tuple(t.name for t in tracks),
        peak,
        source,
        len(text.encode()),
    )


def _animate(anim: Any, vis: Any, viz: Any, track: _Track, rows: np.ndarray) -> None:
    """The arm's keyframes: each visual's pose at each frame (the log's rows ``rows``),
    as ``viz.display`` into meshcat's ``anim.at_frame`` writes them (a position and a
    quaternion track per visual, in the visuals' order), set on the clips at once: through
    meshcat's frames each pose cost a 4x4 eigendecomposition (``quaternion_from_matrix``)
    and a sorted insert, most of a replay's time."""
    from meshcat.animation import AnimationClip, AnimationTrack

    model, data = viz.model, viz.data
    geometry, placed = viz.visual_model, viz.visual_data
    count = len(geometry.geometryObjects)
    positions: list[list[list[float]]] = [[] for _ in range(count)]
    turns: list[list[list[float]]] = [[] for _ in range(count)]
    for i in rows:
        pin.forwardKinematics(model, data, track.q[i])
        pin.updateGeometryPlacements(model, data, geometry, placed)
        for g in range(count):
            placement = placed.oMg[g]
            positions[g].append(placement.translation.tolist())
            turns[g].append(_js_quaternion(placement.rotation))
    keys = list(range(len(rows)))
    for g, obj in enumerate(geometry.geometryObjects):
        node = vis[viz.getViewerNodeName(obj, pin.GeometryType.VISUAL)]
        anim.clips[node.path] = AnimationClip({
            "position": AnimationTrack("position", "vector3", list(keys), positions[g]),
            "quaternion": AnimationTrack("quaternion", "quaternion", list(keys), turns[g]),
        }, fps=anim.default_framerate)  # fmt: skip


def _animate_arrow(anim: Any, node: Any, scene: Scene, track: _Track, rows: np.ndarray) -> None:
    """The force arrow's keyframes (:func:`_place_arrow`'s, animated): its pose, and its
    length as a scale track."""
    from meshcat.animation import AnimationClip, AnimationTrack

    positions, turns, scales = [], [], []
    for i in rows:
        centre, turn, length = _arrow(scene, track.tool[i], float(track.force[i]))
        positions.append(centre.tolist())
        turns.append(_js_quaternion(turn[:3, :3]))
        scales.append([1.0, length, 1.0])
    keys = list(range(len(rows)))
    anim.clips[node.path] = AnimationClip({
        "position": AnimationTrack("position", "vector3", list(keys), positions),
        "quaternion": AnimationTrack("quaternion", "quaternion", list(keys), turns),
        "scale": AnimationTrack("scale", "vector3", list(keys), scales),
    }, fps=anim.default_framerate)  # fmt: skip


def _js_quaternion(rotation: np.ndarray) -> list[float]:
    """A rotation matrix's quaternion as three.js takes it (x, y, z, w), w >= 0 (as
    meshcat's ``quaternion_from_matrix`` gives it)."""
    x, y, z, w = pin.Quaternion(rotation).coeffs().tolist()
    return [-x, -y, -z, -w] if w < 0.0 else [x, y, z, w]


def _draw_room(vis: Any, mg: Any, scene: Scene, tracks: list[_Track]) -> None:
    """The table, the skin at rest and a pedestal under each raised base."""
    h = scene.table_height
    (cx, cy), (hx, hy) = scene.table_center, scene.table_half_extents
    vis["table"].set_object(
        mg.Box([2 * hx, 2 * hy, h]), mg.MeshLambertMaterial(color=_COLOURS["table"])
    )
    vis["table"].set_transform(_translation([cx, cy, h / 2]))
    grid = scene.skin_grid(_SKIN_RESOLUTION)
    quads = grid_quads(*grid.shape[:2])
    faces = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    skin = mg.TriangularMeshGeometry(grid.reshape(-1, 3), faces)
    vis["mannequin"].set_object(
        skin, mg.MeshLambertMaterial(color=_COLOURS["skin"], opacity=0.55, transparent=True)
    )
    for track in tracks:
        x, y, z = track.base.translation
        if z > 0.0:
            node = vis[f"{track.name}_pedestal"]
            node.set_object(
                mg.Cylinder(z, PEDESTAL_RADIUS), mg.MeshLambertMaterial(color=_COLOURS["pedestal"])
            )
            # meshcat's cylinder stands along its y axis
            upright = _rotation_y_to(np.array([0.0, 0.0, 1.0]))
            node.set_transform(_translation([x, y, z / 2]) @ upright)


def _arrow(scene: Scene, tool: np.ndarray, force: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The arrow from the tool into the body along the skin normal, ``FORCE_SCALE`` m per
    N (the force the hand presses with; the skin is drawn translucent to show it): its
    centre (3,) [m], the rotation (4, 4) taking meshcat's cylinder axis (y) along it, and
    its length [m] (at least 0.1 mm: the 1 m cylinder is scaled to it)."""
    inward = -scene.surface_normal(float(tool[0]), float(tool[1]))
    length = max(force, 0.0) * FORCE_SCALE
    return tool + inward * length / 2, _rotation_y_to(inward), max(length, 1e-4)


def _place_arrow(node: Any, scene: Scene, tool: np.ndarray, force: float) -> None:
    """Place the arrow (:func:`_arrow`) at ``node``, scaled to its length."""
    centre, turn, length = _arrow(scene, tool, force)
    node.set_transform(_translation(centre) @ turn @ np.diag([1.0, length, 1.0, 1.0]))


def _aim_camera(vis: Any, scene: Scene) -> None:
    """Look at the back from the side and above (meshcat's camera node is y-up)."""
    (x0, x1), _ = scene.extent
    target = np.array([(x0 + x1) / 2, 0.0, scene.table_height + 0.25])
    vis["/Cameras/default"].set_transform(_translation(target))
    offset = np.array([1.1, -0.85, 0.5])  # world: from beyond the feet, the left, above
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
    )


def _translation(p: Any) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


def _rotation_y_to(d: np.ndarray) -> np.ndarray:
    """Homogeneous rotation taking the y axis to the unit vector ``d``."""
    m = np.eye(4)
    m[:3, :3] = pin.Quaternion.FromTwoVectors(np.array([0.0, 1.0, 0.0]), d).matrix()
    return m


def _ext(value: Any) -> msgpack.ExtType:
    """meshcat's typed arrays (``umsgpack.Ext``) as msgpack extension types."""
    import umsgpack

    if isinstance(value, umsgpack.Ext):
        return msgpack.ExtType(value.type, value.data)
    raise TypeError(f"cannot pack a {type(value).__name__} for the replay")


class _SceneRecorder:
    """What meshcat's server keeps of the commands a ``Visualizer`` sends (the scene tree:
    per node its object, properties, transform and animation), and the static page its
    ``get_scene`` writes from them."""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command: Any) -> None:
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        # the bytes meshcat's own umsgpack would write (checked command by command on a
        # press replay), ten times faster: an animation is tens of thousands of keyframes
        packed = msgpack.packb(data, default=_ext, use_bin_type=True)
        kind = data["type"]
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def html(self, title: str, note: str) -> str:
        """The self-contained page: meshcat's viewer bundle inline, then the commands."""
        import meshcat
        from meshcat.servers.tree import walk

        blobs = []
        for node in walk(self.tree):
            blobs += [
                b
                for b in (node.object, *node.properties, node.transform, node.animation)
                if b is not None
            ]
        bundle = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        commands = json.dumps([base64.b64encode(b).decode("ascii") for b in blobs])
        return _PAGE.format(
            title=html.escape(title),
            note=html.escape(note),
            bundle=bundle.read_text(encoding="utf-8"),
            commands=commands,
        )


# the commands in the order the tree holds them (an object before its transform), decoded
# in place rather than fetched as data: URLs one promise each
_PAGE = """<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#note {{ position: absolute; left: 8px; bottom: 8px; max-width: 60vw; padding: 4px 8px;
         background: rgba(255, 255, 255, 0.85); font-size: 13px; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="note"><b>{title}</b><br>{note}</div>
<script>{bundle}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
for (const blob of {commands}) {{
  viewer.handle_command_bytearray(Uint8Array.from(atob(blob), c => c.charCodeAt(0)));
}}
// replay.html#t=2.5 opens at 2.5 s of the run (paused)
const at = location.hash.match(/t=([0-9.]+)/);
if (at) {{
  viewer.animator.play();
  viewer.animator.pause();
  viewer.animator.seek(parseFloat(at[1]));
}}
document.body.dataset.loaded = "yes";
</script>
</body>
</html>
"""


__all__ = ["DEFAULT_FPS", "FORCE_SCALE", "MAX_FRAMES", "Replay", "replay_plan", "replay_run"]
