"""Shared critic machinery: the protocol methods turn their arguments into a :class:`Query`,
:meth:`BaseCritic.ask` forms the canonical request and its hash, lets the backend answer, and
records the answer in the critic's transcript."""

from __future__ import annotations

import dataclasses
import threading
from collections import Counter
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from pwtf.io import write_json
from pwtf.vlm.protocol import (
    ActionSubspace,
    BestPick,
    CandidatePick,
    Confirmation,
    Image,
    ObjectList,
    Result,
    SubtaskChoice,
    Subtasks,
    Verdict,
    ViewChoice,
    result_to_json,
)
from pwtf.vlm.request import CALLS, Query, build_messages, canonical_request, request_key, template_for

Record = dict[str, Any]
"""Backend-specific detail of one answer (exchanges, errors); JSON-ready, never secrets."""


class BaseCritic:
    """Implements the :class:`~pwtf.vlm.protocol.Critic` methods on top of :meth:`answer`.

    Subclasses set ``critic_name`` / ``backend`` / ``model`` and implement :meth:`answer`.
    """

    critic_name: str = "base"
    backend: str = "base"
    model: str = ""
    concurrency: int = 1
    """Threads :meth:`pick_best_many` may use."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._usage: Counter[str] = Counter()
        self._log: list[dict[str, Any]] = []

    # -- to implement ---------------------------------------------------------------------------
    def answer(self, query: Query, key: str) -> tuple[Result, Record]:
        """Answer ``query`` (whose canonical request hashes to ``key``)."""
        raise NotImplementedError

    def request_params(self) -> dict[str, Any]:
        """Sampling parameters that belong in the cache key."""
        return {"temperature": None, "max_tokens": None, "seed": None}

    def request_extra(self, query: Query) -> dict[str, Any] | None:
        """Anything else the answer depends on (e.g. the oracle's outcomes)."""
        return None

    # -- machinery ------------------------------------------------------------------------------
    def canonical_request(self, query: Query) -> dict[str, Any]:
        template = template_for(query)
        return canonical_request(
            backend=self.backend,
            model=self.model,
            template=template,
            messages=build_messages(query, template),
            extra=self.request_extra(query),
            **self.request_params(),
        )

    def ask(self, query: Query) -> Result:
        """Answer ``query`` and record it; the result carries the request hash."""
        key = request_key(self.canonical_request(query))
        result, record = self.answer(query, key)
        result = dataclasses.replace(result, request_hash=key)
        expected = CALLS[query.call].result_type
        if type(result) is not expected:
            raise TypeError(f"{self.critic_name}: {query.call} returned {type(result).__name__}")
        self._note(query, result, record)
        return result

    def _note(self, query: Query, result: Result, record: Record) -> None:
        entry = {
            "critic": self.critic_name,
            "call": query.call,
            "request_hash": result.request_hash,
            "result": result_to_json(result),
            **record,
        }
        with self._lock:
            self._usage["calls"] += 1
            self._usage["fallbacks"] += int(result.fallback)
            self._log.append(entry)

    def count(self, **amounts: int) -> None:
        """Add to the usage counters (thread-safe)."""
        with self._lock:
            self._usage.update(amounts)

    def usage(self) -> dict[str, int]:
        """Counters accumulated by this critic (calls, requests, tokens, images, ...)."""
        with self._lock:
            return dict(self._usage)

    def transcript(self) -> list[dict[str, Any]]:
        """One entry per answered call, in completion order, each with its ``request_hash``."""
        with self._lock:
            return list(self._log)

    def write_transcript(self, path: str | Path) -> Path:
        """Write :meth:`transcript` and :meth:`usage` as JSON (atomically)."""
        return write_json(
            path, {"critic": self.critic_name, "usage": self.usage(), "calls": self.transcript()}, "vlm"
        )

    # -- protocol methods -----------------------------------------------------------------------
    def list_movable_objects(self, instruction: str, image: Image) -> ObjectList:
        return self.ask(Query("list_movable_objects", instruction, images=(image,)))

    def pick_candidate(self, name: str, crops: Sequence[Image]) -> CandidatePick:
        _need(crops, "pick_candidate: no crops")
        return self.ask(Query("pick_candidate", name=name, images=tuple(crops)))

    def decompose(self, instruction: str, images: Sequence[Image]) -> Subtasks:
        return self.ask(Query("decompose", instruction, images=tuple(images)))

    def current_subtask(
        self, instruction: str, subtasks: Sequence[str], images: Sequence[Image], outcome: Any = None
    ) -> SubtaskChoice:
        """``outcome``: the current simulator state's summary (only the oracle reads it; one copy
        per image rides along as the query's outcomes)."""
        _need(subtasks, "current_subtask: no subtasks")
        outs = tuple(outcome for _ in images) if outcome is not None else None
        q = Query(
            "current_subtask", instruction, images=tuple(images), options=tuple(subtasks), outcomes=outs
        )
        return self.ask(q)

    def choose_view(
        self, instruction: str, subtask: str, views: Mapping[str, Image], forbidden: str | None = None
    ) -> ViewChoice:
        if not [v for v in views if v != forbidden]:
            raise ValueError(
                f"choose_view: no view left to choose from {list(views)} (forbidden: {forbidden})"
            )
        q = Query(
            "choose_view", instruction, subtask, tuple(views.values()), tuple(views), forbidden=forbidden
        )
        return self.ask(q)

    def action_subspace(self, instruction: str, images: Sequence[Image]) -> ActionSubspace:
        return self.ask(Query("action_subspace", instruction, images=tuple(images)))

    def pick_best(
        self, instruction: str, subtask: str, images: Sequence[Image], outcomes: Sequence[Any] | None = None
    ) -> BestPick:
        _need(images, "pick_best: no images")
        outs = tuple(outcomes) if outcomes is not None else None
        return self.ask(Query("pick_best", instruction, subtask, tuple(images), outcomes=outs))

    def pick_best_many(
        self,
        instruction: str,
        subtask: str,
        groups: Sequence[Sequence[Image]],
        outcomes: Sequence[Sequence[Any]] | None = None,
    ) -> list[BestPick]:
        """:meth:`pick_best` for each group (one CEM iteration), up to ``concurrency`` at once;
        results in input order."""
        if outcomes is not None and len(outcomes) != len(groups):
            raise ValueError(f"pick_best_many: {len(outcomes)} outcome lists for {len(groups)} groups")
        outs = list(outcomes) if outcomes is not None else [None] * len(groups)
        workers = max(1, min(self.concurrency, len(groups)))
        if workers == 1:
            return [self.pick_best(instruction, subtask, g, o) for g, o in zip(groups, outs)]
        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="vlm") as pool:
            return list(
                pool.map(lambda go: self.pick_best(instruction, subtask, go[0], go[1]), zip(groups, outs))
            )

    def confirm_grasp(self, instruction: str, subtask: str, images: Sequence[Image]) -> Confirmation:
        return self.ask(Query("confirm_grasp", instruction, subtask, tuple(images)))

    def confirm_release(self, instruction: str, subtask: str, images: Sequence[Image]) -> Confirmation:
        return self.ask(Query("confirm_release", instruction, subtask, tuple(images)))

    def judge_success(self, instruction: str, images: Sequence[Image]) -> Verdict:
        return self.ask(Query("judge_success", instruction, images=tuple(images)))


def _need(items: Sequence[Any], message: str) -> None:
    if len(items) == 0:
        raise ValueError(message)
