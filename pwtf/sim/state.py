"""A loaded world's dynamic state in a small JSON file: what the planner saves after every step.

A pybullet ``.bullet`` file (``p.saveBullet``) serialises every collision shape with the state, so
a twin with a big concave static mesh paid megabytes per saved state. The world in the client
already holds its shapes; a state only needs what moves:

* per body that can move (a base with mass, or a joint that is not fixed; the Franka included):
  the base pose and velocity (centre-of-mass frame, as pybullet reports and resets them) and every
  movable joint's position and velocity (the arm's seven joints and the two fingers among them);
* the break-away joints' records (:meth:`pwtf.synth.world.LoadedWorld.joint_states`), which a
  ``.bullet`` file kept in a ``.joints.json`` beside it.

Nothing else is state between two actions: a grasp is friction (no constraint), every action sets
its own motor targets before its first step (:func:`pwtf.sim.actions.execute`), springs and
gravity come from the loaded world. Floats are written with Python's round-trip ``repr``, so a
restore puts back exactly the numbers read.

Restoring (:func:`apply_state`) first restores the world as it was built, before any collision
detection ran (:attr:`~pwtf.synth.world.LoadedWorld.base_state`; pybullet's ``restoreState``
empties every contact manifold the restored state does not hold), then resets the bodies and
joints: a rollout from it starts with no contact points and finds them afresh. A ``.bullet``
restore instead brings back the contact points saved with the state, with the solver's
warm-start impulses. Neither makes a client forget all of its history (pybullet keeps the
overlapping pairs' order and its collision algorithms across restores), which is why the pool
pins chunks to workers (:class:`pwtf.sim.pool.RolloutPool`): the same restores and actions in
the same order give identical rollouts. ``bench/results/compact_state.md`` measures both restores
against each other and against their own history noise.

>>> save_state(lw, "states/state_003.json")              # doctest: +SKIP
>>> restore_state(lw, "states/state_003.json")           # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pybullet as p

from pwtf.io import StageError, read_json, write_json

SCHEMA = "pwtf.sim_state"
VERSION = 1
SUFFIX = ".json"
"""A compact state's file suffix (``.bullet`` is pybullet's full format, still read)."""


def _movable_bodies(lw) -> dict[str, int]:
    """Name -> body id of every body the simulation can move (the robot as 'robot')."""
    cid = lw.client
    out = {}
    for body, name in sorted(lw.names().items(), key=lambda kv: kv[1]):
        fixed_base = p.getDynamicsInfo(body, -1, physicsClientId=cid)[0] == 0
        if not fixed_base or _movable_joints(cid, body):
            out[name] = body
    return out


def _movable_joints(cid: int, body: int) -> list[int]:
    return [
        j
        for j in range(p.getNumJoints(body, physicsClientId=cid))
        if p.getJointInfo(body, j, physicsClientId=cid)[2] != p.JOINT_FIXED
    ]


def capture_state(lw) -> dict[str, Any]:
    """The world's dynamic state now, JSON-safe (the module docstring says what it holds)."""
    cid = lw.client
    bodies = {}
    for name, body in _movable_bodies(lw).items():
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        lin, ang = p.getBaseVelocity(body, physicsClientId=cid)
        index = _movable_joints(cid, body)
        joints = p.getJointStatesMultiDof(body, index, physicsClientId=cid) if index else []
        bodies[name] = {
            "pose": [*pos, *quat],
            "velocity": [*lin, *ang],
            "joints": [[j, list(s[0]), list(s[1])] for j, s in zip(index, joints)],
        }
    return {
        "schema": SCHEMA,
        "version": VERSION,
        "bodies": bodies,
        "breakable_joints": lw.joint_states(),
    }


def save_state(lw, path) -> Path:
    """Write :func:`capture_state` to ``path`` (atomically)."""
    return write_json(path, capture_state(lw), stage="sim")


def _check(lw, state: Any, path) -> dict[str, int]:
    if not isinstance(state, dict) or state.get("schema") != SCHEMA or state.get("version") != VERSION:
        raise StageError(
            "sim",
            f"not a {SCHEMA} version {VERSION} state",
            path,
            "save it again with pwtf.sim.state.save_state (re-run the plan stage)",
        )
    movable = _movable_bodies(lw)
    saved = state.get("bodies")
    if not isinstance(saved, dict) or set(saved) != set(movable):
        have = sorted(saved) if isinstance(saved, dict) else saved
        raise StageError(
            "sim",
            f"the state's bodies {have} are not the loaded world's movable bodies {sorted(movable)}",
            path,
            "restore it into the twin it was saved from (episode.json's provenance names it)",
        )
    return movable


def apply_state(lw, state: dict[str, Any], path=None) -> None:
    """Put the loaded world ``lw`` in ``state`` (:func:`capture_state`): its as-built state first
    (contact caches emptied), then every body's base and joints, then the break-away joints."""
    if lw.base_state is None:
        raise StageError(
            "sim",
            "this world has no as-built state to restore a compact state over",
            path,
            "load the world with pwtf.synth.world.build_world (or pwtf.twin.load.load)",
        )
    movable = _check(lw, state, path)
    cid = lw.client
    p.restoreState(stateId=lw.base_state, physicsClientId=cid)
    for name, rec in state["bodies"].items():
        body = movable[name]
        pose, vel = rec["pose"], rec["velocity"]
        p.resetBasePositionAndOrientation(body, pose[:3], pose[3:7], physicsClientId=cid)
        p.resetBaseVelocity(body, vel[:3], vel[3:6], physicsClientId=cid)
        for j, q, qd in rec["joints"]:
            p.resetJointStateMultiDof(body, j, q, qd, physicsClientId=cid)
    lw.restore_joint_states(state.get("breakable_joints") or {})


def restore_state(lw, path) -> None:
    """:func:`apply_state` from a file written by :func:`save_state`."""
    apply_state(lw, read_json(path, stage="sim"), path)
