"""Load a twin.json into pybullet: objects, sprung and breakable joints, the Franka, settled.

The twin is turned into an in-memory :class:`pwtf.schemas.World` whose physics are the twin's
estimates and handed to :func:`pwtf.synth.world.build_world`, so the ground-truth world and the
twin share one loader (spring handling, textures, base-frame conventions, :func:`capture`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pybullet as p

from pwtf import schemas
from pwtf.io import StageError
from pwtf.schemas import BoardInfo, Physics, Twin, World, WorldObject
from pwtf.synth import world as W


@dataclass
class TwinWorld:
    """A twin loaded in a pybullet client."""

    twin: Twin
    path: Path
    """twin.json."""
    lw: W.LoadedWorld
    """The loaded world: body ids, joints, springs, ``step``; what :func:`capture` reads."""
    settle_stats: dict
    state_id: int
    """pybullet in-memory state right after settling (``p.restoreState(stateId=...)``)."""
    owns_client: bool = True

    @property
    def client(self) -> int:
        return self.lw.client

    @property
    def bodies(self) -> dict[str, int]:
        return self.lw.bodies

    @property
    def robot(self):
        """The :class:`pwtf.sim.robot.Franka`."""
        return self.lw.robot

    def view(self, name: str) -> schemas.View:
        for v in self.twin.views:
            if v.name == name:
                return v
        raise KeyError(f"twin has no view {name!r}; views: {[v.name for v in self.twin.views]}")

    def close(self) -> None:
        if self.owns_client and p.isConnected(self.client):
            p.disconnect(self.client)


def urdf_origin(el):
    """4x4 transform of a URDF ``<origin xyz rpy>`` element (identity when absent)."""
    import numpy as np

    T = np.eye(4)
    if el is not None:
        T[:3, 3] = [float(v) for v in el.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in el.get("rpy", "0 0 0").split()]
        T[:3, :3] = np.array(p.getMatrixFromQuaternion(p.getQuaternionFromEuler(rpy))).reshape(3, 3)
    return T


def link_rest_frames(urdf) -> dict:
    """Child link name -> 4x4 pose of its URDF frame in the base link's frame, every joint at 0
    (from the joints' ``origin`` elements; chains of links are composed)."""
    import xml.etree.ElementTree as ET

    import numpy as np

    joints = {}
    for j in ET.parse(urdf).getroot().findall("joint"):
        joints[j.find("child").get("link")] = (j.find("parent").get("link"), urdf_origin(j.find("origin")))
    out = {}

    def frame(link, depth=0):
        if link not in joints or depth > len(joints):
            return np.eye(4)
        if link not in out:
            parent, T = joints[link]
            out[link] = frame(parent, depth + 1) @ T
        return out[link]

    for link in joints:
        frame(link)
    return out


def twin_as_world(twin: Twin) -> World:
    """The twin as a World (empty goal: the twin never knows the task's goal)."""
    objects = []
    for o in twin.objects:
        kind = "static" if not o.movable else ("articulated" if o.joints else "movable")
        objects.append(
            WorldObject(
                name=o.name,
                role=o.role,
                kind=kind,
                urdf=o.urdf,
                pose=o.pose,
                physics=Physics(mass=o.mass if o.movable else 0.0, lateral_friction=o.lateral_friction),
                joints=list(o.joints),
                links=dict(o.links),
                breakable_joints=list(o.breakable_joints),
            )
        )
    if twin.background_urdf:
        objects.insert(
            0,
            WorldObject(
                name="background",
                role="table",
                kind="static",
                urdf=twin.background_urdf,
                pose=schemas.Pose([0.0, 0.0, 0.0]),
                physics=Physics(mass=0.0, lateral_friction=0.9),
            ),
        )
    return World(
        task="",
        seed=0,
        instruction="",
        objects=objects,
        robot=twin.robot,
        board=BoardInfo(0, 0, 0.0),
        regions=list(twin.regions),
    )


def load(twin_json, client: int | None = None, settle: bool = True) -> TwinWorld:
    """Build the twin in ``client`` (a new DIRECT client when None), settle it, save its state."""
    path = Path(twin_json)
    if not path.is_file():
        raise StageError(
            "twin", "twin.json is missing", path, "run the twin stage (or export a ground-truth twin)"
        )
    twin = schemas.load(path, Twin, stage="twin")
    owns = client is None
    cid = W.new_client() if owns else client
    try:
        lw = W.build_world(twin_as_world(twin), cid, robot=True, base_dir=path.parent)
        stats = W.settle(lw) if settle else {}
        state = p.saveState(physicsClientId=cid)
    except Exception:
        if owns:
            p.disconnect(cid)
        raise
    return TwinWorld(twin=twin, path=path, lw=lw, settle_stats=stats, state_id=state, owns_client=owns)
