"""Task registry: the paper's tasks, each a scene builder, success criterion and progress measure.

>>> task = get_task("cucumber_basket")
>>> task.instruction
'Put the green cucumber into the basket'
"""

from __future__ import annotations

from pwtf.io import StageError
from pwtf.tasks.base import Layout, Task
from pwtf.tasks.state import SceneState

_REGISTRY: dict[str, Task] = {}


def register_task(task_cls):
    """Class decorator: register one instance of ``task_cls`` under its ``name``."""
    task = task_cls()
    if not task.name or task.name in _REGISTRY:
        raise ValueError(f"task name {task.name!r} is empty or registered twice")
    _REGISTRY[task.name] = task
    return task_cls


def get_task(name: str) -> Task:
    if name not in _REGISTRY:
        raise StageError(
            "task",
            f"unknown task {name!r}; known tasks: {', '.join(known_tasks())}",
            None,
            "set scene.task to one of the known tasks",
        )
    return _REGISTRY[name]


def known_tasks() -> list[str]:
    return sorted(_REGISTRY)


# Importing the task modules registers them.
from pwtf.tasks import cucumber_basket, press_spacebar  # noqa: E402,F401

__all__ = ["Layout", "SceneState", "Task", "get_task", "known_tasks", "register_task"]
from pwtf.tasks import clean_up  # noqa: E402,F401,I001
from pwtf.tasks import water_plant  # noqa: E402,F401,I001
from pwtf.tasks import play_drum  # noqa: E402,F401,I001
from pwtf.tasks import lowest_tune  # noqa: E402,F401,I001
from pwtf.tasks import unplug_charger  # noqa: E402,F401,I001
from pwtf.tasks import pair_shoes  # noqa: E402,F401,I001
