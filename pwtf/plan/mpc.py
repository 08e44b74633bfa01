"""The MPC loop: per step choose the subtask and the view, run CEM, execute the final mean.

Everything happens in the twin: rollouts in the runner's copies (:mod:`pwtf.sim.pool`), the
executed action in this process's twin, restored from the same state file, so the executed step
is exactly the simulated rollout of the mean. Success is judged on the twin's state by the task's
criterion; the goal specification (never any object state) is the only thing read from the ground
truth, and twin objects are mapped onto the goal's names by role (:func:`role_name_map`).

Outputs in ``out_dir``: ``episode.json`` (:class:`pwtf.schemas.Episode`), ``actions.json`` (the
executed 7-D actions) and ``trajectory.json`` (joint targets with gripper commands per control
step, 240 Hz).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p
from tqdm import tqdm

from pwtf import schemas
from pwtf.io import StageError, atomic_path, write_json
from pwtf.plan.cem import CemConfig, cem
from pwtf.schemas import Episode, PlanStep, Twin, World
from pwtf.sim.actions import ACTION_SCALE, ActionConfig, RolloutResult, execute
from pwtf.sim.pool import RenderFn, make_runner, restore_state_file, save_state_file
from pwtf.sim.render import tiny_render
from pwtf.synth.world import TIME_STEP
from pwtf.tasks.state import Contact, ObjectState, RobotState, SceneState, capture


@dataclass
class MpcConfig:
    """The planning loop."""

    max_steps: int = 30
    """Executed steps before giving up (the paper's budget)."""
    time_budget_s: float = 0.0
    """Stop starting new steps after this wall time (the paper: 300 s); 0 = no limit."""
    workers: int = 0
    """Rollout worker processes (0 = serial in this process)."""
    start_method: str = "spawn"
    """multiprocessing start method of the worker pool."""
    seed: int = 0
    """Seeds CEM sampling; the same seed, twin and critic give the same episode."""
    context_size: int = 128
    """Size of the current-state images shown for subtask and view choice."""
    cem: CemConfig = field(default_factory=CemConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    warm_start: bool = False
    """Start each step's CEM at the previous executed action (default: zero motion)."""
    renderer: str = "tiny"
    """How futures (and the context images, prompt grids and video) are drawn: 'tiny'
    (pybullet's TinyRenderer, gripper only), 'layered' (:mod:`pwtf.sim.layered`: the twin's
    Gaussians in layers, the gripper by pybullet, composited by depth; Gaussians sampled from the
    meshes where the twin has none) or 'blank' (black images, for critics that ignore them)."""
    fixed_view: str = ""
    """'' = the critic chooses each step's view (never the previous one). A view name (e.g.
    'top', the paper's "w/o views" ablation) renders every step's futures from that view and
    never asks the critic for a view."""
    use_subtasks: bool = True
    """Ask the critic to decompose the instruction into subtasks and which one is current.
    False = the paper's "w/o subtasks" ablation: the instruction is the only goal (no decompose
    or current-subtask calls)."""
    action_subspace: bool = True
    """At the start, ask the critic which parts of the action the task needs (the appendix:
    rotation and finger locks); the locked dimensions are held fixed in every CEM sample and mean
    (:func:`subspace_locks`) and the answer is recorded in ``episode.json``. False = no call, the
    full 7-D action."""
    grasp_trials: bool = True
    """When an executed action closes the open fingers: lift by ``grasp_lift_m``, keep the grasp
    if the object stays between both fingers and rises with them and the critic confirms,
    otherwise open the fingers again. Releases (opening on a held object) are checked and the
    critic asked to confirm. Every trial motion is simulated and lands in the trajectory."""
    grasp_lift_m: float = 0.03
    """The grasp trial's lift, metres."""
    video_view: str = "front"
    """View of the episode's video of the executed trajectory ('' = no video)."""
    video_size: int = 192
    """Video frame width = height, pixels."""
    video_every: int = 6
    """One video frame every this many simulation steps (240 Hz)."""
    prompt_budget_mb: float = 30.0
    """Prompt grids written beside episode.json stop becoming PNGs (JPEG thumbnails only) once
    they take this much, so an episode folder stays well under 50 MB."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MpcConfig:
        """From a plain mapping (e.g. ``OmegaConf.to_container(cfg.plan)``); ``cem`` may name a
        preset (``preset: paper_code`` or ``small``) plus overrides; unknown keys are errors."""
        from pwtf.plan.cem import paper_code_preset, small_preset

        data = dict(data)
        _check_keys(cls, data)
        if isinstance(data.get("cem"), Mapping):
            c = dict(data["cem"])
            preset = c.pop("preset", None)
            _check_keys(CemConfig, c)
            makers = {
                None: CemConfig,
                "paper": CemConfig,
                "paper_code": paper_code_preset,
                "small": small_preset,
            }
            if preset not in makers:
                raise ValueError(f"unknown CEM preset {preset!r}; known: paper, paper_code, small")
            data["cem"] = makers[preset](**c)
        if isinstance(data.get("action"), Mapping):
            _check_keys(ActionConfig, data["action"])
            data["action"] = ActionConfig(**data["action"])
        return cls(**data)


def _check_keys(cls, data: Mapping[str, Any]) -> None:
    import dataclasses

    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys {unknown}")


# ----------------------------------------------------------------------------- name mapping, oracle


def role_name_map(world: World, twin: Twin) -> dict[str, str]:
    """Twin object name -> ground-truth name: same name, else the unique twin object of the role."""
    twin_names = {o.name for o in twin.objects}
    out = {}
    for o in world.objects:
        if o.name in twin_names:
            out[o.name] = o.name
            continue
        same = [t.name for t in twin.objects if t.role == o.role and t.name not in out]
        if len(same) == 1:
            out[same[0]] = o.name
    return out


def goal_names(goal, world: World) -> tuple[list[str], list[str]]:
    """(object names, 'object/joint' names) the goal specification refers to: every string in it
    (at any depth) that names one of ``world``'s objects, or one of their joints as
    ``<object>/<joint>`` (what the task reads from the state)."""
    objects = {o.name: {j.name for j in o.joints} for o in world.objects}
    found_o: list[str] = []
    found_j: list[str] = []

    def walk(x) -> None:
        if isinstance(x, str):
            obj, _, joint = x.partition("/")
            if not joint and x in objects and x not in found_o:
                found_o.append(x)
            elif joint and joint in objects.get(obj, ()) and x not in found_j:
                found_j.append(x)
        elif isinstance(x, Mapping):
            for v in x.values():
                walk(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                walk(v)

    walk(goal)
    return found_o, found_j


def check_goal_names(world: World, twin: Twin, names: Mapping[str, str], twin_json=None) -> None:
    """StageError (stage ``plan``, the twin's file, what to fix) when the task's goal names an
    object, a part or a joint that the twin lacks under the name map ``names`` (twin name -> goal
    name, :func:`role_name_map`): the task's progress would read it from the twin's state."""
    objects, joints = goal_names(world.goal, world)
    present = set(names.values())
    missing = [n for n in objects if n not in present]
    back = {g: t for t, g in names.items()}
    twin_joints = {o.name: {j.name for j in o.joints} for o in twin.objects}
    for key in joints:
        obj, _, joint = key.partition("/")
        if obj in present and joint not in twin_joints.get(back[obj], ()):
            missing.append(key)
    if missing:
        raise StageError(
            "plan",
            f"the task's goal ({world.task}) names {missing}, which the twin lacks (it has "
            f"{sorted(o.name for o in twin.objects)})",
            twin_json,
            "name them in the twin: an object in segment.movable / segment.targets, a part of one "
            "in twin.build.parts (e.g. a xylophone's bars; conf/objects/<scene>.yaml, "
            "`python -m pwtf.segment.scene_objects`), a joint in twin.build.joints; then re-run the "
            "twin stage",
        )


AXIS_MIN_ELONGATION = 1.15
"""A reconstructed object gets a long axis (:func:`object_axes`) only when its footprint is at
least this much longer than wide (square root of the ratio of its second moments): rounder
footprints (a cup, a plant pot) have no axis to speak of."""


def _collision_points(urdf: Path) -> np.ndarray:
    """Vertices (N x 3, the link frame) of a single-link URDF's collision meshes (OBJ files)."""
    import xml.etree.ElementTree as ET

    pts = []
    root = ET.parse(urdf).getroot()
    link = root.find("link")
    for col in link.findall("collision") if link is not None else []:
        mesh = col.find("geometry/mesh")
        if mesh is None or not mesh.get("filename", "").endswith(".obj"):
            continue
        path = urdf.parent / mesh.get("filename")
        if not path.is_file():
            continue
        scale = np.array([float(x) for x in mesh.get("scale", "1 1 1").split()], float)
        origin = col.find("origin")
        xyz = np.zeros(3)
        rpy = np.zeros(3)
        if origin is not None:
            xyz = np.array([float(x) for x in origin.get("xyz", "0 0 0").split()], float)
            rpy = np.array([float(x) for x in origin.get("rpy", "0 0 0").split()], float)
        R = np.array(p.getMatrixFromQuaternion(p.getQuaternionFromEuler(rpy.tolist()))).reshape(3, 3)
        v = [
            [float(x) for x in line.split()[1:4]]
            for line in path.read_text().splitlines()
            if line.startswith("v ")
        ]
        if v:
            pts.append((np.asarray(v, float) * scale) @ R.T + xyz)
    return np.concatenate(pts) if pts else np.zeros((0, 3))


AXIS_SIGN_SHIFT = 0.01
"""The long axis points to the footprint's wider end when the area centroid sits at least this
fraction of the length off the middle (else its yaw is taken in (-pi/2, pi/2])."""


def footprint_axis(points: np.ndarray) -> tuple[float, float]:
    """(yaw of the long axis, elongation) of the points' horizontal footprint: the principal axes
    of the area of their 2-D convex hull (not of the vertices, whose density follows the mesher);
    elongation = sqrt(major / minor second moment), 1.0 when undefined. The axis points to the
    wider end, where the hull's area centroid lies (a drum stick's ball head, the synthetic
    assets' +x), when that end is clear (:data:`AXIS_SIGN_SHIFT`); else the yaw is in
    (-pi/2, pi/2] (a symmetric cucumber or basket: either way is the same axis)."""
    from scipy.spatial import ConvexHull

    xy = np.asarray(points, float)[:, :2]
    if len(xy) < 3:
        return 0.0, 1.0
    try:
        hull = ConvexHull(xy)
    except Exception:  # all points on a line or a point: no area
        return 0.0, 1.0
    x, y = xy[hull.vertices, 0], xy[hull.vertices, 1]  # counter-clockwise
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    if area <= 1e-12:
        return 0.0, 1.0
    cx, cy = ((x + x1) * cross).sum() / (6 * area), ((y + y1) * cross).sum() / (6 * area)
    ixx = ((x * x + x * x1 + x1 * x1) * cross).sum() / 12 - area * cx * cx
    iyy = ((y * y + y * y1 + y1 * y1) * cross).sum() / 12 - area * cy * cy
    ixy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cross).sum() / 24 - area * cx * cy
    w, v = np.linalg.eigh(np.array([[ixx, ixy], [ixy, iyy]]))
    yaw = float(np.arctan2(v[1, 1], v[0, 1]))
    yaw = math.remainder(yaw, math.pi)
    if yaw <= -math.pi / 2 + 1e-12:
        yaw += math.pi
    u = np.array([math.cos(yaw), math.sin(yaw)])
    along = np.c_[x, y] @ u
    length = float(along.max() - along.min())
    if float(np.array([cx, cy]) @ u) < (along.max() + along.min()) / 2 - AXIS_SIGN_SHIFT * length:
        yaw = math.remainder(yaw + math.pi, 2 * math.pi)
    return yaw, float(np.sqrt(w[1] / max(w[0], 1e-18)))


@dataclass(frozen=True)
class ObjectAxis:
    """How the oracle reads a reconstructed elongated object's frame (:func:`object_axes`): turned
    by ``yaw`` about its own z (x along the long axis), its origin moved by ``centre`` (x, y in the
    turned frame, metres) to the middle of the footprint's extent, the synthetic assets'
    convention ("base frame at the bottom centre", a drum stick's at its length's middle)."""

    yaw: float
    centre: tuple[float, float] = (0.0, 0.0)


CENTRE_MIN_ELONGATION = 2.5
""":func:`object_axes` moves the origin to the footprint's middle only for a footprint at least
this elongated: a rod's centre of mass leans to its heavy end (a drum stick's head), a compact
object's footprint to its light appendages (a charger's cable, a basket's handle). Frame error
against the asset's, horizontal, on the default _s0 twins (centre of mass -> footprint's middle):
drum stick (elongation 6.1-6.5) 8.3 -> 4.0 and 10.9 -> 5.5 mm, shoes (3.0-3.4) 5.3 -> 0.9,
2.6 -> 1.4, 2.5 -> 3.0, 7.9 -> 5.9 mm, cucumber (3.6) 0.6 -> 1.5 mm; kept at the centre of mass:
sponge (1.6) 0.6 (3.3 centred), basket (1.2) 2.4 (3.8), charger (1.3) 5.1 (17.3) mm."""


def object_axes(twin: Twin, twin_json) -> dict[str, ObjectAxis]:
    """Twin object name -> :class:`ObjectAxis` for each elongated movable object of a
    reconstructed twin.

    A reconstructed object's frame is the table's at the scan (identity orientation), its origin
    at the solid's centre of mass: its quaternion says nothing about which way the object lies,
    and the tasks' progress measures read an object's axes from its quaternion as the synthetic
    assets define them (the cucumber's and the basket's long axis is their x). So the oracle turns
    each elongated reconstructed object's frame by the long axis of its footprint
    (:func:`footprint_axis` on its collision mesh), and moves a rod's origin from the centre of
    mass to the footprint's middle (:data:`CENTRE_MIN_ELONGATION`): the twin's own geometry,
    never the ground truth. Without the turn the approach measure asked the fingers to close along
    the reconstructed cucumber (it lies along y; its frame says x), and the default main job's
    first pinch came at step 27 of 30;
    without the move a drum stick's head and grasp points, offsets from the middle of its length,
    sat 8-11 mm towards its heavy head (play_drum_s0, lowest_tune_s0), a bar's width off on the
    xylophone. A ground-truth twin's frames are the assets' own: none."""
    if twin.source != "reconstruction":
        return {}
    base = Path(twin_json).parent
    out = {}
    for o in twin.objects:
        if not o.movable or not o.urdf:
            continue
        urdf = base / o.urdf
        if not urdf.is_file():
            continue
        pts = _collision_points(urdf)
        if len(pts) < 3:
            continue
        yaw, elongation = footprint_axis(pts)
        if elongation < AXIS_MIN_ELONGATION:
            continue
        centre = (0.0, 0.0)
        if elongation >= CENTRE_MIN_ELONGATION:
            u = np.array([math.cos(yaw), math.sin(yaw)])
            along, across = pts[:, :2] @ u, pts[:, :2] @ [-u[1], u[0]]
            centre = (float(along.max() + along.min()) / 2, float(across.max() + across.min()) / 2)
        out[o.name] = ObjectAxis(yaw, centre)
    return out


def _turned(obj: ObjectState, axis: ObjectAxis) -> ObjectState:
    """``obj`` in the frame ``axis`` describes: turned about its own z, origin moved in it."""
    q = p.multiplyTransforms(
        [0, 0, 0], obj.quaternion, [0, 0, 0], p.getQuaternionFromEuler([0, 0, axis.yaw])
    )[1]
    R = np.array(p.getMatrixFromQuaternion(q)).reshape(3, 3)
    pos = np.asarray(obj.position, float) + R @ np.array([axis.centre[0], axis.centre[1], 0.0])
    return dataclasses.replace(obj, position=[float(x) for x in pos], quaternion=list(q))


def rename_state(
    state: SceneState, names: Mapping[str, str], axes: Mapping[str, ObjectAxis] | None = None
) -> SceneState:
    """``state`` with twin names replaced by ground-truth names (joints 'obj/joint' too);
    ``axes`` (twin name -> :class:`ObjectAxis`, :func:`object_axes`) turns and recentres those
    objects' frames first."""

    def n(x: str) -> str:
        return names.get(x, x)

    def j(key: str) -> str:
        obj, _, rest = key.partition("/")
        return f"{n(obj)}/{rest}" if rest else n(obj)

    axes = axes or {}
    return SceneState(
        objects={n(k): (_turned(v, axes[k]) if k in axes else v) for k, v in state.objects.items()},
        joints={j(k): v for k, v in state.joints.items()},
        contacts=[
            Contact(*sorted((n(c.a), n(c.b))), c.force, c.penetration, c.fingers, c.pinched)
            for c in state.contacts
        ],
        robot=state.robot,
    )


def step_budget(task, max_steps: int) -> int:
    """The episode's step budget: ``plan.mpc.max_steps`` (the paper's 30) times the task's
    :attr:`pwtf.tasks.base.Task.step_budget_scale`."""
    return max(1, round(max_steps * float(getattr(task, "step_budget_scale", 1.0))))


def twin_goal(
    task, goal: dict, twin_json, names: Mapping[str, str], axes: Mapping[str, ObjectAxis] | None = None
) -> dict:
    """The task's goal bound to the twin (:meth:`pwtf.tasks.base.Task.bind`) from the twin's own
    settled state before any action, in the goal's names: what the oracle and the twin's success
    check read. Reads nothing of the ground truth but the goal."""
    from pwtf.tasks.state import capture
    from pwtf.twin.load import load

    tw = load(twin_json)
    try:
        return task.bind(goal, rename_state(capture(tw.lw), names, axes))
    finally:
        tw.close()


def state_from_outcome(d: Mapping[str, Any]) -> SceneState:
    """Inverse of :meth:`RolloutResult.outcome` (the part a SceneState holds)."""
    return SceneState(
        objects={k: ObjectState(**v) for k, v in d["objects"].items()},
        joints=dict(d.get("joints", {})),
        contacts=[Contact(**c) for c in d.get("contacts", [])],
        robot=RobotState(**d["robot"]) if d.get("robot") else None,
    )


ORACLE_TRUNCATION_PENALTY = 0.05
"""Subtracted from a truncated rollout's progress by the oracle: the motion stopped early (an arm
link hit the scene, the hand pressed the table, a joint neared its limit), so executing it is
worth less than an outcome as good that completes (the paper's code, too, scores truncated
rollouts last)."""


def oracle_score_fn(
    task, goal: dict, names: Mapping[str, str] | None = None, axes: Mapping[str, ObjectAxis] | None = None
) -> Callable[[Any], float]:
    """outcome (dict or :class:`RolloutResult`) -> the task's progress on the simulated state,
    less :data:`ORACLE_TRUNCATION_PENALTY` when the rollout was truncated. ``axes``: see
    :func:`object_axes`."""
    names, axes = dict(names or {}), dict(axes or {})

    def score(outcome) -> float:
        if isinstance(outcome, RolloutResult):
            state, truncated = outcome.state, outcome.truncated
        else:
            state, truncated = state_from_outcome(outcome), bool(outcome.get("truncated"))
        value = float(task.progress(rename_state(state, names, axes), goal))
        return value - ORACLE_TRUNCATION_PENALTY * float(truncated)

    score.__qualname__ = f"progress[{task.name}]"
    return score


def oracle_stage_fn(
    task, goal: dict, names: Mapping[str, str] | None = None, axes: Mapping[str, ObjectAxis] | None = None
) -> Callable[[Any], int]:
    """outcome (dict or :class:`RolloutResult`) -> index of the task's current subtask
    (:meth:`pwtf.tasks.base.Task.current_subtask`), for the oracle's ``current_subtask``."""
    names, axes = dict(names or {}), dict(axes or {})

    def stage(outcome) -> int:
        state = outcome.state if isinstance(outcome, RolloutResult) else state_from_outcome(outcome)
        return int(task.current_subtask(rename_state(state, names, axes), goal))

    return stage


# ----------------------------------------------------------------------------- the loop


def subspace_locks(sub) -> dict[int, float]:
    """Action dimension -> fixed value from a critic's :class:`pwtf.vlm.ActionSubspace`: a locked
    rotation holds the rotation deltas (3-5) at 0; locked fingers hold the finger command (6) at
    1 (closed) or 0 (open)."""
    out: dict[int, float] = {}
    if sub is None:
        return out
    if sub.lock_rotation:
        out.update({3: 0.0, 4: 0.0, 5: 0.0})
    if sub.lock_fingers:
        out[6] = 1.0 if sub.fingers_closed else 0.0
    return out


def _context(tw, render_fn: RenderFn, size: int) -> dict[str, np.ndarray]:
    return {v.name: render_fn(tw, v, size) for v in tw.twin.views}


def _held_z(tw, body: int) -> float:
    from pwtf.tasks.state import base_pose

    return float(base_pose(tw.client, body)[0][2])


def grasp_trial(
    tw, critic, instruction: str, subtask: str, cfg: MpcConfig, render_fn: RenderFn, on_step=None
):
    """After an action closed the fingers on an object: lift a little; keep the grasp if the
    object stays between both fingers and rises with them and the critic confirms it, else open
    the fingers again (all simulated). Closing on nothing is recorded and left alone (closed
    fingers press and push). Returns (event, extra rollouts); ``event['fingers_closed']`` is the
    finger state afterwards."""
    names = tw.lw.names()
    body = tw.robot.grasped()
    ev: dict[str, Any] = dict(kind="grasp_trial", object=names.get(body) if body is not None else None)
    done = []
    if body is None:
        ev.update(held=False, confirmed=None, kept=False, fingers_closed=True)
        ev["why"] = "nothing between both fingers after closing: no trial, the fingers stay closed"
        return ev, done
    z0 = _held_z(tw, body)
    lift = execute(tw, None, [0, 0, cfg.grasp_lift_m, 0, 0, 0, 1], cfg.action, on_step)
    done.append(lift)
    rise = _held_z(tw, body) - z0
    holds = tw.robot.grasped() == body and rise >= 0.5 * cfg.grasp_lift_m and not lift.truncated
    ev.update(held=bool(holds), lift_m=cfg.grasp_lift_m, object_rise_m=float(rise))
    if holds:
        views = _context(tw, render_fn, cfg.context_size)
        conf = critic.confirm_grasp(instruction, subtask, list(views.values()))
        ev.update(confirmed=bool(conf.yes), request=conf.request_hash, fallback=conf.fallback)
        ev["kept"] = bool(conf.yes)
        ev["why"] = "held and confirmed" if conf.yes else "the critic did not confirm the grasp"
    else:
        ev.update(confirmed=None, kept=False)
        ev["why"] = "lost in the lift" if not lift.truncated else f"lift truncated: {lift.reason}"
    if not ev["kept"]:
        done.append(execute(tw, None, [0, 0, 0, 0, 0, 0, 0], cfg.action, on_step))  # open again
    ev["fingers_closed"] = bool(ev["kept"])
    return ev, done


def release_check(tw, critic, instruction: str, subtask: str, held: str, cfg: MpcConfig, render_fn: RenderFn):
    """After an action opened the fingers on a held object: did it leave the gripper, and does
    the critic confirm the release?"""
    body = tw.robot.grasped()
    released = body is None or tw.lw.names().get(body) != held
    views = _context(tw, render_fn, cfg.context_size)
    conf = critic.confirm_release(instruction, subtask, list(views.values()))
    return dict(
        kind="release",
        object=held,
        released=bool(released),
        confirmed=bool(conf.yes),
        request=conf.request_hash,
        fallback=conf.fallback,
    )


def keep_hold_if_cut(tw, state_file, action, closed: bool, held: str | None, cfg: MpcConfig):
    """(the action to execute, whether its release was dropped). Opening the fingers on a held
    object in a motion that gets cut is not done: a truncated future stops at the cut, before
    the fingers move, so no scored future showed the release; the fingers stay closed. Seen
    with the wrist in its limit margin, where most futures are cut and the CEM mean's finger
    value drifts below 0.5 by chance, dropping the stick (play_drum_s0). Leaves the twin in
    ``state_file``'s state."""
    action = list(action)
    if not (closed and held is not None and action[6] < 0.5):
        return action, False
    trial = execute(tw, None, action, cfg.action)
    restore_state_file(tw, state_file)
    if not trial.truncated:
        return action, False
    action[6] = 1.0
    return action, True


class _Recorder:
    """Video frames of the executed trajectory and the prompt grids, kept under a size budget."""

    def __init__(self, tw, out_dir: Path, cfg: MpcConfig, render_fn: RenderFn):
        self.tw, self.out_dir, self.cfg, self.render_fn = tw, out_dir, cfg, render_fn
        self.view = None
        if cfg.video_view:
            names = [v.name for v in tw.twin.views]
            self.view = tw.view(cfg.video_view if cfg.video_view in names else names[0])
        self.frames: list[np.ndarray] = []
        self.prompt_bytes = 0
        self.prompt_dir = out_dir / "prompts"
        if self.prompt_dir.exists():
            import shutil

            shutil.rmtree(self.prompt_dir)

    def frame(self) -> None:
        if self.view is not None:
            self.frames.append(self.render_fn(self.tw, self.view, self.cfg.video_size))

    def on_step(self, k: int) -> None:
        if self.view is not None and k % max(1, self.cfg.video_every) == 0:
            self.frame()

    def prompts(self, step: int, grids: list[np.ndarray]) -> list[str]:
        """Final iteration as PNG (JPEG once over budget), earlier ones as small JPEG thumbnails."""
        from PIL import Image

        self.prompt_dir.mkdir(parents=True, exist_ok=True)
        out = []
        for it, g in enumerate(grids):
            img = Image.fromarray(g)
            final = it == len(grids) - 1
            if final and self.prompt_bytes < self.cfg.prompt_budget_mb * 1e6:
                path = self.prompt_dir / f"step_{step:03d}_iter_{it}.png"
                img.save(path, optimize=False, compress_level=6)
            else:
                path = self.prompt_dir / f"step_{step:03d}_iter_{it}.jpg"
                scale = min(1.0, 480 / max(img.size))
                if scale < 1:
                    img = img.resize((max(1, int(img.width * scale)), max(1, int(img.height * scale))))
                img.save(path, quality=70)
            self.prompt_bytes += path.stat().st_size
            out.append(path.name)
        return out

    def write_video(self) -> str:
        if not self.frames:
            return ""
        from pwtf.score.media import video

        enc = video(self.frames, fps=240 / max(1, self.cfg.video_every))
        if enc is None:
            return ""
        data, mime = enc
        name = "trajectory.mp4" if mime == "video/mp4" else "trajectory.gif"
        with atomic_path(self.out_dir / name, "plan") as tmp:
            tmp.write_bytes(data)
        return name


def run_episode(
    twin_json,
    critic,
    task,
    goal: dict,
    out_dir,
    cfg: MpcConfig | None = None,
    instruction: str | None = None,
    scene: str = "",
    names: Mapping[str, str] | None = None,
    render_fn: RenderFn = tiny_render,
    method: str = "pwtf",
    progress: bool = False,
    axes: Mapping[str, ObjectAxis] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> Episode:
    """Plan and execute in the twin until the task's success criterion holds or the budget ends.

    ``task`` is a :class:`pwtf.tasks.Task`, ``goal`` its goal specification, ``names`` the
    twin -> goal name map (identity by default), ``axes`` the reconstructed objects' long axes
    (:func:`object_axes`, as the oracle's score uses them) for the success check. Writes episode.json, actions.json,
    trajectory.json, the video of the executed trajectory and the prompt grids under ``out_dir``
    and returns the episode. ``progress`` shows a bar over the steps with the task's progress in
    the twin (the stage turns it on; the suite has its own bar per trial). ``provenance`` is
    recorded as episode.json's (:func:`pwtf.plan.provenance.episode_provenance`).
    """
    from pwtf.twin.load import load

    cfg = cfg or MpcConfig()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    instruction = instruction or task.instruction
    names, axes = dict(names or {}), dict(axes or {})
    t_start = time.perf_counter()
    rng = np.random.default_rng(cfg.seed)
    tw = load(twin_json)
    views = [v.name for v in tw.twin.views]
    if cfg.fixed_view and cfg.fixed_view not in views:
        tw.close()
        raise StageError(
            "plan",
            f"plan.mpc.fixed_view={cfg.fixed_view!r} is not a view of the twin",
            twin_json,
            f"use one of {views}, or '' to let the critic choose",
        )
    runner = make_runner(twin_json, cfg.workers, cfg.action, render_fn, cfg.start_method)
    states_dir = out_dir / "states"
    if states_dir.is_dir():  # a rerun into the same folder keeps no state of the earlier episode
        import shutil

        shutil.rmtree(states_dir)
    rec = _Recorder(tw, out_dir, cfg, render_fn)
    steps: list[PlanStep] = []
    subspace: dict[str, Any] = {}
    executed: list[dict] = []
    trajectory: list[list[float]] = []
    traj_step: list[int] = []
    success = False
    closed = False
    try:
        p.restoreState(stateId=tw.state_id, physicsClientId=tw.client)
        state_file = save_state_file(tw, states_dir / "state_000.json")
        ctx = _context(tw, render_fn, cfg.context_size)
        rec.frame()
        dec = critic.decompose(instruction, list(ctx.values())) if cfg.use_subtasks else None
        subtasks = (list(dec.items) or [instruction]) if dec is not None else [instruction]
        sub = critic.action_subspace(instruction, list(ctx.values())) if cfg.action_subspace else None
        locks = subspace_locks(sub)
        if sub is not None:
            subspace = dict(
                lock_rotation=bool(sub.lock_rotation),
                lock_fingers=bool(sub.lock_fingers),
                fingers_closed=bool(sub.fingers_closed),
                locked={str(k): v for k, v in locks.items()},
                request=sub.request_hash,
                fallback=sub.fallback,
            )
        fingers_locked = 6 in locks
        prev_view: str | None = None
        prev_action = None
        max_steps = step_budget(task, cfg.max_steps)
        bar = tqdm(total=max_steps, desc=f"plan {scene}".strip(), unit="step", disable=not progress)
        for k in range(max_steps):
            if cfg.time_budget_s and time.perf_counter() - t_start > cfg.time_budget_s:
                break
            timings: dict[str, float] = {}
            requests = [dec.request_hash] if k == 0 and dec is not None and dec.request_hash else []
            if k == 0 and sub is not None and sub.request_hash:
                requests.append(sub.request_hash)
            t0 = time.perf_counter()
            if k > 0:
                ctx = _context(tw, render_fn, cfg.context_size)
            timings["context_render"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            if cfg.use_subtasks and len(subtasks) > 1:
                now = capture(tw.lw).to_dict() if critic.critic_name == "oracle" else None
                st = critic.current_subtask(instruction, subtasks, list(ctx.values()), outcome=now)
                requests += [st.request_hash] if st.request_hash else []
                subtask = subtasks[min(max(st.index, 0), len(subtasks) - 1)]
            else:
                subtask = subtasks[0]
            if cfg.fixed_view:
                view_name = cfg.fixed_view
            else:
                forbidden = prev_view if len(views) > 1 else None
                vc = critic.choose_view(instruction, subtask, ctx, forbidden=forbidden)
                requests += [vc.request_hash] if vc.request_hash else []
                view_name = (
                    vc.name
                    if vc.name in views and vc.name != forbidden
                    else next(v for v in views if v != forbidden)
                )
            timings["choose"] = time.perf_counter() - t0
            held_body = tw.robot.grasped()
            held = tw.lw.names().get(held_body) if held_body is not None else None
            init = prev_action if (cfg.warm_start and prev_action is not None) else None
            if init is None:
                init = np.zeros(7)
                init[6] = 1.0 if closed and held is not None else 0.0
            res = cem(
                runner,
                state_file,
                critic,
                instruction,
                subtask,
                tw.view(view_name),
                cfg.cem,
                rng,
                init,
                fixed=locks,
            )
            for key, v in res.timings_s.items():
                timings[f"cem_{key}"] = v
            # Execute the final mean from the same state the rollouts started from.
            t0 = time.perf_counter()
            restore_state_file(tw, state_file)
            action, kept_closed = keep_hold_if_cut(tw, state_file, res.action, closed, held, cfg)
            done = execute(tw, None, action, cfg.action, rec.on_step)
            timings["execute"] = time.perf_counter() - t0
            motions = [done]
            events: list[dict[str, Any]] = []
            if kept_closed:
                events.append(
                    dict(
                        kind="release_skipped",
                        object=held,
                        why=f"the opening motion was cut ({done.reason or 'truncated'}): kept holding",
                    )
                )
            cmd_closed = bool(action[6] >= 0.5)
            t0 = time.perf_counter()
            twin_state = rename_state(capture(tw.lw), names, axes)
            done_now = bool(task.success(twin_state, goal))
            # Locked fingers never try or release a grasp (a failed trial would open them).
            trials = cfg.grasp_trials and not fingers_locked
            if cmd_closed and not closed and trials and not done_now:
                ev, extra = grasp_trial(tw, critic, instruction, subtask, cfg, render_fn, rec.on_step)
                events.append(ev)
                motions += extra
                cmd_closed = bool(ev["fingers_closed"])
            elif not cmd_closed and closed and held is not None and trials:
                events.append(release_check(tw, critic, instruction, subtask, held, cfg, render_fn))
            timings["gripper_events"] = time.perf_counter() - t0
            requests += [e["request"] for e in events if e.get("request")]
            closed = cmd_closed
            state_file = save_state_file(tw, states_dir / f"state_{k + 1:03d}.json")
            for m in motions:
                trajectory += m.trajectory
                traj_step += [k] * len(m.trajectory)
            twin_state = rename_state(capture(tw.lw), names, axes)
            success = bool(task.success(twin_state, goal))
            progress = float(task.progress(twin_state, goal))
            executed.append(
                dict(
                    step=k,
                    action=action,
                    finger_closed=bool(action[6] >= 0.5),
                    truncated=done.truncated,
                    reason=done.reason,
                    grasped=done.grasped,
                    progress_in_twin=progress,
                    events=events,
                )
            )
            note = f"progress_in_twin={progress:.4f} rollouts={res.rollouts} truncated={res.truncated}"
            if done.truncated:
                note += f" executed_truncated={done.reason}"
            for e in events:
                note += f" {e['kind']}:" + ("kept" if e.get("kept") or e.get("released") else "no")
            t0 = time.perf_counter()
            prompt_files = rec.prompts(k, res.grids)
            timings["record_prompts"] = time.perf_counter() - t0
            steps.append(
                PlanStep(
                    index=k,
                    subtask=subtask,
                    view=view_name,
                    action=action,
                    cem=res.iterations,
                    requests=requests + res.requests,
                    timings_s=timings,
                    success_in_twin=success,
                    note=note + (f" prompts={','.join(prompt_files)}" if prompt_files else ""),
                    progress=progress,
                    events=events,
                )
            )
            prev_view, prev_action = view_name, action
            bar.set_postfix_str(f"progress {progress:.2f}, {subtask[:40]}", refresh=False)
            bar.update(1)
            if success:
                break
        bar.close()
    finally:
        runner.close()
        try:
            video_name = rec.write_video()
        finally:
            tw.close()
    usage = {k: float(v) for k, v in critic.usage().items()}
    media = {"prompts": "prompts"} if rec.prompt_dir.is_dir() else {}
    if video_name:
        media["video"] = video_name
    episode = Episode(
        scene=scene,
        method=method,
        critic=critic.critic_name,
        instruction=instruction,
        seed=cfg.seed,
        steps=steps,
        subtasks=subtasks,
        success_in_twin=success,
        wall_time_s=time.perf_counter() - t_start,
        usage=usage,
        config=dataclasses.asdict(cfg),
        action_subspace=subspace,
        media=media,
        provenance=dict(provenance or {}),
    )
    schemas.save(out_dir / "episode.json", episode, stage="plan")
    write_json(
        out_dir / "actions.json",
        {
            "format": "7-D: dx, dy, dz (m), rx, ry, rz (axis-angle rad, table frame), finger (>=0.5 closed)",
            "scale": ACTION_SCALE.tolist(),
            "actions": executed,
        },
        stage="plan",
    )
    write_json(
        out_dir / "trajectory.json",
        {
            "dt": TIME_STEP,
            "columns": [f"panda_joint{i}" for i in range(1, 8)] + ["finger_joint1", "finger_joint2"],
            "gripper": "finger targets in metres: 0.0 closed, 0.04 open",
            "targets": trajectory,
            "plan_step": traj_step,
        },
        stage="plan",
    )
    return episode


def make_render_fn(name: str) -> RenderFn:
    """The renderer named by :attr:`MpcConfig.renderer`."""
    from pwtf.sim.render import blank_render

    if name == "tiny":
        return tiny_render
    if name == "blank":
        return blank_render
    if name == "layered":
        from pwtf.sim.layered import LayeredRenderer

        return LayeredRenderer()
    raise StageError("plan", f"unknown plan.mpc.renderer {name!r}", fix="use 'tiny', 'layered' or 'blank'")


def plan(
    twin_json,
    world_json,
    out_dir,
    critic_cfg,
    cfg: MpcConfig | None = None,
    scene: str = "",
    render_fn: RenderFn | None = None,
    progress: bool = False,
) -> Episode:
    """The plan stage's entry point: reads the task name, instruction and goal (only) from the
    ground-truth world.json, builds the critic (the oracle gets the task's progress as its score)
    and runs the episode. The episode records the world's identity (task, seed, hash of the file;
    :mod:`pwtf.plan.provenance`) so the score stage can check it is executed in the same world."""
    from pwtf.plan.provenance import episode_provenance
    from pwtf.tasks import get_task
    from pwtf.vlm import make_critic

    world = schemas.load(world_json, World, stage="plan")
    twin = schemas.load(twin_json, Twin, stage="plan")
    task = get_task(world.task)
    names = role_name_map(world, twin)
    check_goal_names(world, twin, names, twin_json)
    axes = object_axes(twin, twin_json)
    goal = task.plan_goal(twin_goal(task, world.goal, twin_json, names, axes))
    critic = make_critic(critic_cfg, score_fn=oracle_score_fn(task, goal, names, axes))
    if hasattr(critic, "set_stages"):  # the oracle's subtasks: the task's progress stages
        critic.set_stages(task.subtasks(goal), oracle_stage_fn(task, goal, names, axes))
    if hasattr(critic, "set_action_subspace"):  # the oracle's locks: what the task needs
        critic.set_action_subspace(not task.needs_rotation, not task.needs_fingers, task.keep_closed)
    cfg = cfg or MpcConfig()
    render_fn = render_fn or make_render_fn(cfg.renderer)
    return run_episode(
        twin_json,
        critic,
        task,
        goal,
        out_dir,
        cfg,
        world.instruction,
        scene or twin.scene,
        names,
        render_fn,
        progress=progress,
        axes=axes,
        provenance=episode_provenance(scene or twin.scene, world_json, world, twin_json, twin),
    )
