"""The critic protocol: what the planner may ask a VLM (or a stand-in) and what it gets back.

Every call takes typed inputs (an instruction, a subtask, images as ``uint8`` arrays of shape
``(H, W, 3)``, names) and returns a frozen dataclass, never a raw string. Indices in results are
0-based (the prompts number images from 1; the parsers convert). Every result also carries

* ``reasoning``: the critic's explanation (the VLM's reasoning text, or why a stand-in chose),
* ``request_hash``: sha256 of the canonical request (see :mod:`pwtf.vlm.cache`), so an episode log
  can point at the cached exchange; ``None`` only where no request could be formed,
* ``fallback``: ``True`` when no valid answer was obtained (parse failures after every re-ask, or a
  transport failure with ``on_error="fallback"``) and the call's recorded default was used.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

Image = np.ndarray
"""An RGB image: ``uint8`` array of shape ``(H, W, 3)``."""


@dataclass(frozen=True)
class Result:
    """Fields every critic answer carries (see the module docstring)."""

    reasoning: str = field(default="", kw_only=True)
    request_hash: str | None = field(default=None, kw_only=True)
    fallback: bool = field(default=False, kw_only=True)


@dataclass(frozen=True)
class ObjectList(Result):
    """Objects named for a task: ``movable`` ones the robot moves, static ``targets`` they go to."""

    movable: list[str]
    targets: list[str]


@dataclass(frozen=True)
class CandidatePick(Result):
    """Which numbered candidate crop shows the named object; ``None`` when none of them does."""

    index: int | None


@dataclass(frozen=True)
class Subtasks(Result):
    """The task split into ordered subtasks (sub goals)."""

    items: list[str]


@dataclass(frozen=True)
class SubtaskChoice(Result):
    """0-based index of the subtask the robot is working on now."""

    index: int


@dataclass(frozen=True)
class ViewChoice(Result):
    """Name of the camera view to render the futures from."""

    name: str


@dataclass(frozen=True)
class ActionSubspace(Result):
    """Which action dimensions stay fixed during the whole task."""

    lock_rotation: bool
    lock_fingers: bool
    fingers_closed: bool


@dataclass(frozen=True)
class BestPick(Result):
    """0-based index of the best candidate future in one group."""

    index: int


@dataclass(frozen=True)
class Confirmation(Result):
    """Whether a grasp (or a release) succeeded."""

    yes: bool


@dataclass(frozen=True)
class Verdict(Result):
    """Whether the whole task is done."""

    success: bool


RESULT_TYPES: dict[str, type[Result]] = {
    cls.__name__: cls
    for cls in (
        ObjectList,
        CandidatePick,
        Subtasks,
        SubtaskChoice,
        ViewChoice,
        ActionSubspace,
        BestPick,
        Confirmation,
        Verdict,
    )
}


def result_to_json(result: Result) -> dict[str, Any]:
    """A JSON-ready dict of ``result`` with its type name under ``"type"``."""
    return {"type": type(result).__name__, **dataclasses.asdict(result)}


def result_from_json(data: Mapping[str, Any]) -> Result:
    """Inverse of :func:`result_to_json`; raises ``ValueError`` for an unknown or malformed record."""
    data = dict(data)
    cls = RESULT_TYPES.get(str(data.pop("type", "")))
    if cls is None:
        raise ValueError(f"unknown result type in record: {data!r:.200}")
    names = {f.name for f in dataclasses.fields(cls)}
    if set(data) != names:
        raise ValueError(f"{cls.__name__} record has fields {sorted(data)}, expected {sorted(names)}")
    return cls(**data)


@runtime_checkable
class Critic(Protocol):
    """What the planner asks. Implementations: ``OpenAICritic``, ``RandomCritic``, ``OracleCritic``,
    and ``CachedCritic`` around any of them."""

    critic_name: str

    def list_movable_objects(self, instruction: str, image: Image) -> ObjectList: ...

    def pick_candidate(self, name: str, crops: Sequence[Image]) -> CandidatePick: ...

    def decompose(self, instruction: str, images: Sequence[Image]) -> Subtasks: ...

    def current_subtask(
        self, instruction: str, subtasks: Sequence[str], images: Sequence[Image], outcome: Any = None
    ) -> SubtaskChoice: ...

    def choose_view(
        self, instruction: str, subtask: str, views: Mapping[str, Image], forbidden: str | None = None
    ) -> ViewChoice: ...

    def action_subspace(self, instruction: str, images: Sequence[Image]) -> ActionSubspace: ...

    def pick_best(
        self,
        instruction: str,
        subtask: str,
        images: Sequence[Image],
        outcomes: Sequence[Any] | None = None,
    ) -> BestPick: ...

    def pick_best_many(
        self,
        instruction: str,
        subtask: str,
        groups: Sequence[Sequence[Image]],
        outcomes: Sequence[Sequence[Any]] | None = None,
    ) -> list[BestPick]: ...

    def confirm_grasp(self, instruction: str, subtask: str, images: Sequence[Image]) -> Confirmation: ...

    def confirm_release(self, instruction: str, subtask: str, images: Sequence[Image]) -> Confirmation: ...

    def judge_success(self, instruction: str, images: Sequence[Image]) -> Verdict: ...

    def usage(self) -> dict[str, int]: ...

    def transcript(self) -> list[dict[str, Any]]: ...
