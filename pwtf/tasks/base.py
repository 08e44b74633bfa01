"""The task interface: every task registers the same fixed hooks (ManiSkill-style).

* ``build(rng, distractors, assets)`` -> :class:`Layout`: objects (assets written through
  ``assets``), goal regions and the goal specification, randomised by ``rng``.
* ``success(state, goal)`` and ``progress(state, goal)`` read only a
  :class:`pwtf.tasks.state.SceneState` and the goal dictionary (it lands in world.json).
* ``scripted_solution(world, state)`` -> Franka waypoints, for tests and demonstrations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pwtf.schemas import Region, World, WorldObject
from pwtf.tasks.state import SceneState


@dataclass
class Layout:
    objects: list[WorldObject]
    regions: list[Region] = field(default_factory=list)
    goal: dict[str, Any] = field(default_factory=dict)


class Task:
    """Base class; subclasses set ``name`` and ``instruction`` and implement the hooks."""

    name: str = ""
    instruction: str = ""

    def build(self, rng: np.random.Generator, distractors: int, assets) -> Layout:
        raise NotImplementedError

    def success(self, state: SceneState, goal: dict) -> bool:
        raise NotImplementedError

    def bind(self, goal: dict, start: SceneState) -> dict:
        """The goal for one world (the ground-truth world or a twin, names already the goal's)
        from that world's own state before any action. A criterion that compares with how things
        were at the start (a charger against the seat it started in) records it here in that
        world's frames: a reconstructed twin's object frames are not the assets' (its origins sit
        at the reconstructed solids, not where the asset's URDF puts them), so offsets written in
        the assets' frames do not carry over. Default: the goal as it is."""
        return goal

    def plan_goal(self, goal: dict) -> dict:
        """The goal the planner aims at in a twin (its success stops the episode, its progress is
        the oracle's score): the task's goal, tightened where a twin's outcome is known not to carry
        over to the world. The score judges both worlds by the task's own goal. Default: unchanged."""
        return goal

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense score in [0, 1]; 1 when the goal is reached."""
        raise NotImplementedError

    step_budget_scale: float = 1.0
    """The task's planning budget as a multiple of ``plan.mpc.max_steps`` (the paper's 30 steps
    for a task of one grasp and one move; a task of several such moves scales it)."""

    needs_rotation: bool = True
    """The task needs the gripper to turn (the oracle critic's ``action_subspace`` answer; False
    locks the rotation deltas at 0 in every planning step)."""
    needs_fingers: bool = True
    """The task needs the fingers to open and close (False locks them, see ``keep_closed``)."""
    keep_closed: bool = False
    """With ``needs_fingers`` False: the fingers stay closed (pressing with the fingertips)."""

    subtask_names: tuple[str, ...] = ()
    """The staged progress's stages as subtasks, in order (empty: the instruction alone)."""

    def subtasks(self, goal: dict) -> list[str]:
        """The subtasks an oracle critic decomposes the instruction into: one per stage of the
        task's staged progress (:func:`pwtf.tasks.more_common.staged`); [] = no decomposition."""
        return list(self.subtask_names)

    def current_subtask(self, state: SceneState, goal: dict) -> int:
        """Index into :meth:`subtasks` of the stage ``state`` is in, read off the staged
        progress: with two stages (grasp, then use) the second once the object is held (progress
        at least :data:`pwtf.tasks.more_common.HOLD_W`, which only holding states reach)."""
        from pwtf.tasks.more_common import HOLD_W

        n = len(self.subtasks(goal))
        if n <= 1:
            return 0
        return min(n - 1, int(self.progress(state, goal) >= HOLD_W - 1e-9))

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Waypoints (:class:`pwtf.sim.robot.Waypoint`) that solve the task from ``state``."""
        raise NotImplementedError
