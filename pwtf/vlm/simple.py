"""Stand-in critics without a VLM: ``random`` (negative control) and ``oracle`` (upper bound that
scores simulator outcomes with the task's own progress measure)."""

from __future__ import annotations

import dataclasses
import hashlib
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pwtf.io import dumps
from pwtf.vlm.base import BaseCritic, Record
from pwtf.vlm.protocol import (
    ActionSubspace,
    BestPick,
    CandidatePick,
    Confirmation,
    ObjectList,
    Result,
    SubtaskChoice,
    Subtasks,
    Verdict,
    ViewChoice,
)
from pwtf.vlm.request import Query


@dataclass
class Defaults:
    """Answers a stand-in critic gives to the calls it does not decide itself."""

    movable: list[str] = field(default_factory=list)
    """Movable objects reported by ``list_movable_objects``."""
    targets: list[str] = field(default_factory=list)
    """Target objects reported by ``list_movable_objects``."""
    subtasks: list[str] | None = None
    """Subtasks from ``decompose``; ``None`` = the instruction as the single subtask."""
    candidate: int | None = None
    """Answer of ``pick_candidate`` (0-based), ``None`` = none of the crops."""
    lock_rotation: bool = False
    """``action_subspace``: keep the gripper's rotation fixed."""
    lock_fingers: bool = False
    """``action_subspace``: keep the fingers fixed."""
    fingers_closed: bool = False
    """``action_subspace``: fingers stay closed (with ``lock_fingers``)."""
    grasp_ok: bool = True
    """Answer of ``confirm_grasp``."""
    release_ok: bool = True
    """Answer of ``confirm_release``."""
    success: bool = False
    """Answer of ``judge_success``."""


def outcome_digest(outcomes: Sequence[Any]) -> str:
    """sha256 of the outcomes' JSON (dataclasses are expanded). Outcomes that cannot be written
    as JSON get a random digest, so a cached oracle answer is never reused for them."""
    items = [
        dataclasses.asdict(o) if dataclasses.is_dataclass(o) and not isinstance(o, type) else o
        for o in outcomes
    ]
    try:
        text = dumps(items)
    except (TypeError, ValueError):
        return f"uncacheable-{uuid.uuid4().hex}"
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _default_answer(critic: str, defaults: Defaults, q: Query) -> Result:
    why = f"critic: {critic} (constructor default)"
    if q.call == "list_movable_objects":
        return ObjectList(list(defaults.movable), list(defaults.targets), reasoning=why)
    if q.call == "pick_candidate":
        idx = (
            defaults.candidate
            if defaults.candidate is not None and defaults.candidate < len(q.images)
            else None
        )
        return CandidatePick(idx, reasoning=why)
    if q.call == "decompose":
        return Subtasks(list(defaults.subtasks) if defaults.subtasks else [q.instruction], reasoning=why)
    if q.call == "action_subspace":
        d = defaults
        return ActionSubspace(d.lock_rotation, d.lock_fingers, d.fingers_closed, reasoning=why)
    if q.call == "confirm_grasp":
        return Confirmation(defaults.grasp_ok, reasoning=why)
    if q.call == "confirm_release":
        return Confirmation(defaults.release_ok, reasoning=why)
    if q.call == "judge_success":
        return Verdict(defaults.success, reasoning=why)
    raise ValueError(f"no default for call {q.call!r}")


class RandomCritic(BaseCritic):
    """Uniform choices from a seeded RNG: the negative control. Choices (best result, view,
    current stage, candidate crop) are uniform; other calls return ``defaults``."""

    critic_name = "random"
    backend = "random"

    def __init__(self, seed: int = 0, defaults: Defaults | None = None) -> None:
        super().__init__()
        self.seed = seed
        self.model = f"seed={seed}"
        self.defaults = defaults or Defaults()
        self._rng = np.random.default_rng(seed)

    def request_params(self) -> dict[str, Any]:
        return {"temperature": None, "max_tokens": None, "seed": self.seed}

    def _draw(self, n: int) -> int:
        with self._lock:
            return int(self._rng.integers(n))

    def answer(self, query: Query, key: str) -> tuple[Result, Record]:
        why = f"critic: random (uniform pick, seed {self.seed})"
        if query.call == "pick_best":
            return BestPick(self._draw(len(query.images)), reasoning=why), {}
        if query.call == "choose_view":
            allowed = [v for v in query.names if v != query.forbidden]
            return ViewChoice(allowed[self._draw(len(allowed))], reasoning=why), {}
        if query.call == "current_subtask":
            return SubtaskChoice(self._draw(len(query.options)), reasoning=why), {}
        if query.call == "pick_candidate":
            k = self._draw(len(query.images) + 1)  # one more outcome: none of them
            return CandidatePick(k if k < len(query.images) else None, reasoning=why), {}
        if query.call == "action_subspace":  # random locks
            rot, fingers, closed = (bool(self._draw(2)) for _ in range(3))
            return ActionSubspace(rot, fingers, fingers and closed, reasoning=why), {}
        return _default_answer("random", self.defaults, query), {}


class OracleCritic(BaseCritic):
    """Picks the future whose simulator outcome scores highest under ``score_fn`` (the task's
    progress measure, supplied by the planner): an upper bound, not a VLM. Ties go to the lower
    index. Views rotate through the allowed list. With ``subtasks`` and ``stage_fn`` (the task's
    stages, :meth:`pwtf.tasks.base.Task.subtasks`), ``decompose`` answers the stages and
    ``current_subtask`` the stage of the current state's outcome; other calls (and those two
    without them) return ``defaults``."""

    critic_name = "oracle"
    backend = "oracle"

    def __init__(
        self,
        score_fn: Callable[[Any], float],
        defaults: Defaults | None = None,
        subtasks: Sequence[str] | None = None,
        stage_fn: Callable[[Any], int] | None = None,
    ) -> None:
        super().__init__()
        self.score_fn = score_fn
        self.model = getattr(score_fn, "__qualname__", type(score_fn).__name__)
        self.defaults = defaults or Defaults()
        self._view_turn = 0
        self.subspace: tuple[bool, bool, bool] | None = None
        self.set_stages(subtasks, stage_fn)

    def set_stages(self, subtasks: Sequence[str] | None, stage_fn: Callable[[Any], int] | None) -> None:
        """Subtasks from the task's staged progress and outcome -> index of the current one.
        Subtasks set in ``defaults`` win (then ``current_subtask`` answers 0, the default)."""
        explicit = bool(self.defaults.subtasks)
        self.subtasks = [] if explicit else list(subtasks or [])
        self.stage_fn = None if explicit or not self.subtasks else stage_fn

    def set_action_subspace(self, lock_rotation: bool, lock_fingers: bool, fingers_closed: bool) -> None:
        """The ``action_subspace`` answer from the task's needs (:attr:`pwtf.tasks.base.Task.needs_rotation`,
        ``needs_fingers``, ``keep_closed``) instead of ``defaults``."""
        self.subspace = (bool(lock_rotation), bool(lock_fingers), bool(lock_fingers and fingers_closed))

    def request_extra(self, query: Query) -> dict[str, Any] | None:
        if query.call == "action_subspace" and self.subspace is not None:
            return {"task_needs": list(self.subspace)}
        if query.outcomes is None:
            return None
        return {"outcomes": outcome_digest(query.outcomes)}

    def answer(self, query: Query, key: str) -> tuple[Result, Record]:
        if query.call == "pick_best":
            return self._pick_best(query.outcomes), {}
        if query.call == "choose_view":
            with self._lock:  # next view in the list, skipping the forbidden one
                while True:
                    name = query.names[self._view_turn % len(query.names)]
                    self._view_turn += 1
                    if name != query.forbidden:
                        break
            return ViewChoice(name, reasoning="critic: oracle (views in rotation)"), {}
        if query.call == "action_subspace" and self.subspace is not None:
            return ActionSubspace(*self.subspace, reasoning="critic: oracle (the task's needs)"), {}
        if query.call == "decompose" and self.subtasks:
            return Subtasks(list(self.subtasks), reasoning="critic: oracle (the task's progress stages)"), {}
        if query.call == "current_subtask":
            if self.stage_fn is None or not query.outcomes:
                return SubtaskChoice(0, reasoning="critic: oracle (constructor default)"), {}
            index = int(self.stage_fn(query.outcomes[0]))
            index = min(max(index, 0), len(query.options) - 1)
            return SubtaskChoice(index, reasoning="critic: oracle (stage of the current state)"), {}
        return _default_answer("oracle", self.defaults, query), {}

    def _pick_best(self, outcomes: Sequence[Any] | None) -> BestPick:
        if outcomes is None:
            raise ValueError("the oracle critic needs outcomes (simulator-state summaries) for pick_best")
        scores = [float(self.score_fn(o)) for o in outcomes]
        best = int(np.argmax(scores))
        why = "critic: oracle (argmax of score_fn) scores " + ", ".join(f"{s:.4g}" for s in scores)
        return BestPick(best, reasoning=why)
