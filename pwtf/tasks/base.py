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

    def progress(self, state: SceneState, goal: dict) -> float:
        """Dense score in [0, 1]; 1 when the goal is reached."""
        raise NotImplementedError

    def scripted_solution(self, world: World, state: SceneState | None = None) -> list:
        """Waypoints (:class:`pwtf.sim.robot.Waypoint`) that solve the task from ``state``."""
        raise NotImplementedError
