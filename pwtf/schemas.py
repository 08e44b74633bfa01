"""Artifact schemas shared between stages: typed dataclasses with validating readers.

Each manifest carries ``schema`` (its name) and ``version``. Readers check both and every field's
type and shape, and name the file and the field that is wrong. Later changes bump the version;
a reader refuses a version it does not know rather than guessing.

Conventions: see :mod:`pwtf.geometry` (table frame, OpenCV camera-to-world, metres) and
:mod:`pwtf.board` (the chessboard). Quaternions are (x, y, z, w), as pybullet uses them.
Relative paths in a manifest are relative to the manifest's own folder.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pwtf.io import StageError, read_json, write_json

Matrix = list[list[float]]


class SchemaError(StageError):
    pass


def _fail(stage, path, where, msg):
    raise SchemaError(stage, f"{where or '<root>'}: {msg}", path,
                      "regenerate the file with the stage that writes it (or fix that field)")


def _check_matrix(value, rows, cols, where):
    if (not isinstance(value, list) or len(value) != rows
            or any(not isinstance(r, list) or len(r) != cols for r in value)):
        raise ValueError(f"{where}: expected a {rows}x{cols} matrix")


def _parse(tp, value, stage, path, where):
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _parse(a, value, stage, path, where)
            except SchemaError as exc:
                errors.append(str(exc))
        _fail(stage, path, where, f"does not match {tp}: {value!r}")
    if origin is Literal:
        if value not in args:
            _fail(stage, path, where, f"must be one of {list(args)}, got {value!r}")
        return value
    if origin is list:
        if not isinstance(value, list):
            _fail(stage, path, where, f"expected a list, got {type(value).__name__}")
        return [_parse(args[0], v, stage, path, f"{where}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            _fail(stage, path, where, f"expected an object, got {type(value).__name__}")
        return {k: _parse(args[1], v, stage, path, f"{where}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, stage, path, where)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            _fail(stage, path, where, f"expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(stage, path, where, f"expected an integer, got {value!r}")
        return value
    if tp in (str, bool):
        if not isinstance(value, tp):
            _fail(stage, path, where, f"expected {tp.__name__}, got {value!r}")
        return value
    raise TypeError(f"unsupported schema type {tp}")


def from_dict(cls, data, stage="io", path=None, where=""):
    """Build dataclass ``cls`` from JSON data, validating every field."""
    if not isinstance(data, dict):
        _fail(stage, path, where, f"expected an object for {cls.__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        _fail(stage, path, where, f"unknown field(s) {sorted(unknown)} for {cls.__name__}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        sub = f"{where}.{f.name}" if where else f.name
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                _fail(stage, path, sub, "required field is missing")
            continue
        kwargs[f.name] = _parse(hints[f.name], data[f.name], stage, path, sub)
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        try:
            check()
        except ValueError as exc:
            _fail(stage, path, where, str(exc))
    return obj


def to_dict(obj) -> dict:
    return dataclasses.asdict(obj)


# ----------------------------------------------------------------------------- common parts


@dataclass
class Pose:
    position: list[float]
    """x, y, z in metres, table frame."""
    quaternion: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0])
    """x, y, z, w."""

    def validate(self):
        if len(self.position) != 3 or len(self.quaternion) != 4:
            raise ValueError("pose needs position[3] and quaternion[4] (x, y, z, w)")
        n = math.sqrt(sum(q * q for q in self.quaternion))
        if abs(n - 1.0) > 1e-3:
            raise ValueError(f"quaternion is not unit length (norm {n:.4f})")


@dataclass
class Joint:
    name: str
    type: Literal["prismatic", "revolute", "fixed"]
    axis: list[float]
    """Unit axis in the parent link frame."""
    lower: float = 0.0
    upper: float = 0.0
    stiffness: float = 0.0
    """Spring-like return towards ``rest`` (N/m or N·m/rad), applied by the simulator each step."""
    damping: float = 0.0
    rest: float = 0.0
    link: str = ""
    """Child link name in the URDF."""


@dataclass
class BreakableJoint:
    """A fixed connection of the object that lists it (the child) to another object (the parent)
    that gives way above a pulling force: a plug held in its socket.

    The simulator holds the child at :attr:`pose` in the parent's frame while connected and removes
    the connection once the pull, averaged over :attr:`filter_steps` simulation steps, exceeds
    :attr:`break_force` (see :class:`pwtf.synth.world.Breakable`).
    """

    name: str
    parent: str
    """Name of the object (of the same world or twin) the child is held by."""
    pose: Pose
    """The child link's frame in the parent link's frame while connected (URDF frames)."""
    break_force: float
    """Pull in newtons above which the connection gives way."""
    axis: list[float] = field(default_factory=list)
    """Unit direction, parent link frame, along which the pull is measured (child moving that way
    pulls); empty: the magnitude of the whole force the connection carries."""
    parent_link: str = ""
    """Parent URDF link or named part ('' = the parent's base)."""
    link: str = ""
    """Child URDF link or named part ('' = the child's base)."""
    filter_steps: int = 8
    """Moving average of the pull over this many simulation steps (contact spikes do not break it)."""
    collide_connected: bool = True
    """Whether the child and its parent collide while connected. A reconstructed twin sets False:
    its plug and socket are two solids fused where the socket's recess was never seen, so a push on
    the plug drove it into the socket's solid and the contact, not a pull, broke the joint. Once
    broken, the two collide again as soon as they no longer touch."""

    def validate(self):
        if not self.name or not self.parent:
            raise ValueError("a breakable joint needs a name and a parent object")
        where = f"breakable joint '{self.name}'"
        if not self.break_force > 0:
            raise ValueError(f"{where}: break_force must be > 0 N, got {self.break_force}")
        if self.axis and (len(self.axis) != 3 or abs(math.sqrt(sum(a * a for a in self.axis)) - 1) > 1e-3):
            raise ValueError(f"{where}: axis must be empty or a unit 3-vector, got {self.axis}")
        if self.filter_steps < 1:
            raise ValueError(f"{where}: filter_steps must be >= 1")


# ----------------------------------------------------------------------------- cameras.json


@dataclass
class CameraFrame:
    file: str
    """Undistorted pinhole image, relative to cameras.json."""
    c2w: Matrix
    """Camera-to-world 4x4, OpenCV convention, table frame, metres."""
    source_index: int = -1
    """Index of the frame in the source video (-1 if unknown)."""

    def validate(self):
        _check_matrix(self.c2w, 4, 4, "c2w")


@dataclass
class Cameras:
    width: int
    height: int
    K: Matrix
    """3x3 pinhole intrinsics shared by all frames (pixel centres at integers)."""
    frames: list[CameraFrame]
    schema: Literal["pwtf.cameras"] = "pwtf.cameras"
    version: Literal[1] = 1
    frame: Literal["table", "arbitrary"] = "table"
    """"table": metric, chessboard-aligned; "arbitrary": no board, scale and frame arbitrary."""
    source: str = ""
    """Where the poses came from: 'ground_truth', 'sfm', ..."""

    def validate(self):
        _check_matrix(self.K, 3, 3, "K")
        if self.width <= 0 or self.height <= 0:
            raise ValueError("width and height must be positive")
        if not self.frames:
            raise ValueError("no frames")


# ----------------------------------------------------------------------------- world.json


@dataclass
class Physics:
    mass: float
    lateral_friction: float = 0.8
    spinning_friction: float = 0.001
    rolling_friction: float = 0.0001
    restitution: float = 0.0
    linear_damping: float = 0.04
    angular_damping: float = 0.04


@dataclass
class WorldObject:
    name: str
    """Unique name in the world, e.g. 'cucumber'."""
    role: str
    """What the task calls it: 'movable', 'container', 'keyboard', 'distractor', ..."""
    kind: Literal["movable", "static", "articulated"]
    urdf: str
    """URDF (relative to world.json) whose visual meshes carry the textures."""
    pose: Pose
    """Pose of the URDF base frame (not the centre of mass)."""
    physics: Physics
    mesh: str = ""
    """Watertight surface mesh (OBJ, relative), in the URDF base frame, for metrics."""
    joints: list[Joint] = field(default_factory=list)
    links: dict[str, str] = field(default_factory=dict)
    """Named parts (e.g. 'spacebar') -> URDF link name."""
    breakable_joints: list[BreakableJoint] = field(default_factory=list)
    """Connections holding this object to another one until pulled hard enough (a plug)."""


@dataclass
class Region:
    """A static goal region of the task, an axis-aligned box in the table frame."""

    name: str
    center: list[float]
    half_extents: list[float]


@dataclass
class RobotSpec:
    urdf: str = "franka_panda/panda.urdf"
    """Relative to pybullet_data unless it is a path that exists."""
    base_pose: Pose = field(default_factory=lambda: Pose([0.0, 0.0, 0.0]))
    hidden_in_scan: bool = True


@dataclass
class BoardInfo:
    inner_cols: int
    inner_rows: int
    square_m: float


@dataclass
class World:
    task: str
    seed: int
    instruction: str
    objects: list[WorldObject]
    robot: RobotSpec
    board: BoardInfo
    regions: list[Region] = field(default_factory=list)
    goal: dict[str, Any] = field(default_factory=dict)
    """The task's goal specification (which object goes where): the only part an oracle may read."""
    table_size: list[float] = field(default_factory=lambda: [1.2, 0.9])
    schema: Literal["pwtf.world"] = "pwtf.world"
    version: Literal[1] = 1

    def validate(self):
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise ValueError(f"object names are not unique: {names}")
        check_breakable_parents(self.objects)


# ----------------------------------------------------------------------------- scene.json


@dataclass
class SceneManifest:
    """data/scenes/<S>/scene.json: what every stage after `scan` knows of a scene, synthetic or not."""

    name: str
    kind: Literal["synthetic", "capture"]
    instruction: str
    board: BoardInfo
    robot: RobotSpec
    video: str = ""
    """The scan video, relative to scene.json ('' when the capture is an image folder)."""
    images: str = ""
    """A folder of images, relative to scene.json ('' for a video)."""
    task: str = ""
    ground_truth: str = ""
    """Folder of the ground truth (synthetic scenes only; only metrics and scoring read it)."""
    schema: Literal["pwtf.scene"] = "pwtf.scene"
    version: Literal[1] = 1

    def validate(self):
        if bool(self.video) == bool(self.images):
            raise ValueError("exactly one of 'video' and 'images' must be set")


# ----------------------------------------------------------------------------- twin.json


@dataclass
class View:
    name: str
    """'front', 'left', 'right', 'top'."""
    width: int
    height: int
    K: Matrix
    c2w: Matrix

    def validate(self):
        _check_matrix(self.K, 3, 3, "K")
        _check_matrix(self.c2w, 4, 4, "c2w")


@dataclass
class TwinObject:
    name: str
    role: str
    urdf: str
    """Relative to twin.json."""
    pose: Pose
    movable: bool = True
    mass: float = 0.1
    lateral_friction: float = 0.9
    gaussians: str = ""
    """3DGS-style PLY of this object's Gaussians in object-local coordinates (relative)."""
    joints: list[Joint] = field(default_factory=list)
    links: dict[str, str] = field(default_factory=dict)
    breakable_joints: list[BreakableJoint] = field(default_factory=list)
    link_gaussians: dict[str, str] = field(default_factory=dict)
    """URDF child link name -> PLY of the Gaussians of that jointed part, in the link's own URDF
    frame (relative); they follow the link's joint. Empty: ``gaussians`` holds all of them."""


def check_breakable_parents(objects) -> None:
    """Every breakable joint's parent is another object of the list (ValueError naming it)."""
    names = {o.name for o in objects}
    for o in objects:
        for b in o.breakable_joints:
            if b.parent == o.name or b.parent not in names:
                raise ValueError(
                    f"object '{o.name}': breakable joint '{b.name}': parent must be another object "
                    f"of the file, got '{b.parent}' (objects: {sorted(names)})"
                )


@dataclass
class Twin:
    scene: str
    source: Literal["reconstruction", "ground_truth"]
    robot: RobotSpec
    objects: list[TwinObject]
    background_urdf: str = ""
    background_gaussians: str = ""
    regions: list[Region] = field(default_factory=list)
    views: list[View] = field(default_factory=list)
    schema: Literal["pwtf.twin"] = "pwtf.twin"
    version: Literal[1] = 1

    def validate(self):
        check_breakable_parents(self.objects)


# ----------------------------------------------------------------------------- episode.json


@dataclass
class CemIteration:
    iteration: int
    mean: list[float]
    std: list[float]
    picks: list[int]
    """Index of each group's pick among the scored candidates."""


@dataclass
class PlanStep:
    index: int
    subtask: str
    view: str
    action: list[float]
    """7-D: gripper position delta (3, m), rotation delta (3, axis-angle rad), finger (0 open, 1 closed)."""
    cem: list[CemIteration] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    """Critic request hashes (keys into the response cache)."""
    timings_s: dict[str, float] = field(default_factory=dict)
    success_in_twin: bool = False
    note: str = ""
    progress: float = 0.0
    """The task's progress measure on the twin's state after the step (0 = start, 1 = done)."""
    events: list[dict[str, Any]] = field(default_factory=list)
    """Gripper events of the step: grasp trials (close, small lift, held?, critic's confirmation,
    kept or released) and releases, each a dict with ``kind``."""


@dataclass
class Episode:
    """episode.json: a planned episode (:func:`pwtf.plan.mpc.run_episode`). Beside it:
    ``actions.json`` (the executed 7-D actions with their outcomes), ``trajectory.json`` (the joint
    targets per simulation step), the media (:attr:`media`) and ``states/``: the twin's state at the
    start and after every executed step, ``state_000.json`` .. ``state_<len(steps)>.json``, each a
    compact state (:mod:`pwtf.sim.state`: schema ``pwtf.sim_state`` version 1; per movable body its
    base pose and velocity and its joints' positions and velocities, the break-away joints'
    records), a few KB, restored onto the loaded twin (:func:`pwtf.sim.pool.restore_state_file`).
    Episodes planned before them hold pybullet's ``state_<k>.bullet.gz`` (every collision shape
    included; a ``.joints.json`` beside each); those are still read
    (:func:`pwtf.sim.pool.episode_state_file`)."""

    scene: str
    method: str
    critic: str
    instruction: str
    seed: int
    steps: list[PlanStep]
    subtasks: list[str] = field(default_factory=list)
    success_in_twin: bool = False
    critic_verdict: bool | None = None
    wall_time_s: float = 0.0
    usage: dict[str, float] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    """The planner's settings (:class:`pwtf.plan.mpc.MpcConfig` as a dict), ablation flags included:
    ``fixed_view``, ``use_subtasks``, ``cem.refit``."""
    action_subspace: dict[str, Any] = field(default_factory=dict)
    """The critic's answer at the start (:class:`pwtf.vlm.ActionSubspace`): ``lock_rotation``,
    ``lock_fingers``, ``fingers_closed``, ``locked`` (action dimension -> the value every CEM sample
    holds it at), ``request``, ``fallback``; empty when not asked (``plan.mpc.action_subspace``)."""
    media: dict[str, str] = field(default_factory=dict)
    """Files beside episode.json: ``video`` (the executed trajectory in the twin), ``prompts``
    (folder of prompt grids: final CEM iteration PNG, earlier ones JPEG thumbnails)."""
    provenance: dict[str, Any] = field(default_factory=dict)
    """What it was planned with (:func:`pwtf.plan.provenance.episode_provenance`): ``scene``,
    ``world`` (task, layout seed, SHA-256 of world.json), ``twin`` (scene, SHA-256 of twin.json);
    empty in episodes written before it was recorded. The score stage identifies the scene by it."""
    schema: Literal["pwtf.episode"] = "pwtf.episode"
    version: Literal[1] = 1


# ----------------------------------------------------------------------------- metrics

STAGE_METRICS: dict[str, tuple[str, ...]] = {
    "scan": ("frames", "width", "height", "board_visible_fraction", "settle_displacement_mm_max"),
    "poses": ("registered", "total", "registered_fraction", "reprojection_error_px",
              "alignment_residual_mm", "scale_error_pct"),
    "splat": ("psnr", "ssim", "num_gaussians", "fit_time_s", "peak_memory_mb"),
    "mesh": ("num_vertices", "num_faces"),
    "segment": ("objects",),
    "twin": ("objects",),
    "plan": ("steps", "success_in_twin", "wall_time_s"),
    "score": ("success", "final_progress", "twin_success"),
}
"""Keys every stage's metrics.json must contain; ground-truth keys come on top where known."""


def check_metrics(stage: str, metrics: dict, path=None) -> dict:
    missing = [k for k in STAGE_METRICS[stage] if k not in metrics]
    if missing:
        _fail(stage, path, "", f"metrics.json lacks {missing}")
    return metrics


_KINDS = {"pwtf.cameras": Cameras, "pwtf.world": World, "pwtf.twin": Twin, "pwtf.episode": Episode}


def load(path, cls, stage="io"):
    """Read and validate a manifest of type ``cls``; errors name the file and the field."""
    data = read_json(path, stage)
    expect = cls.__dataclass_fields__["schema"].default
    if isinstance(data, dict):
        if data.get("schema") != expect:
            _fail(stage, path, "schema", f"expected '{expect}', got {data.get('schema')!r}")
        known = typing.get_args(typing.get_type_hints(cls)["version"])
        if data.get("version") not in known:
            raise SchemaError(stage, f"unknown {expect} version {data.get('version')!r} "
                              f"(this pwtf reads {list(known)})", path,
                              "re-run the stage that wrote it with this version of pwtf")
    return from_dict(cls, data, stage, Path(path))


def save(path, obj, stage="io"):
    return write_json(path, to_dict(obj), stage)
