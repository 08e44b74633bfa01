"""Queries (one critic call, backend-independent), chat messages built from templates, and the
canonical request form whose sha256 is the cache key."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pwtf.vlm import parsers
from pwtf.vlm.images import check_image, decode_data_url, pixel_hash
from pwtf.vlm.prompts import PromptTemplate, load_template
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


@dataclass(frozen=True, eq=False)
class Query:
    """One critic call with its inputs, independent of the backend that answers it."""

    call: str
    """Protocol method name; also the prompt template name."""
    instruction: str = ""
    """The task instruction."""
    subtask: str = ""
    """The active subtask, for calls that use one."""
    images: tuple[np.ndarray, ...] = ()
    """Images in prompt order, each uint8 (H, W, 3)."""
    names: tuple[str, ...] = ()
    """Per-image names (view names for ``choose_view``); empty otherwise."""
    options: tuple[str, ...] = ()
    """Subtask list for ``current_subtask``."""
    name: str = ""
    """Object name for ``pick_candidate``."""
    forbidden: str | None = None
    """View that may not be chosen (``choose_view``)."""
    outcomes: tuple[Any, ...] | None = field(default=None, compare=False)
    """Simulator-state summaries, one per image (``pick_best``; only the oracle reads them)."""

    def __post_init__(self) -> None:
        for i, image in enumerate(self.images):
            check_image(image, f"{self.call}: image {i}")
        if self.names and len(self.names) != len(self.images):
            raise ValueError(f"{self.call}: {len(self.names)} names for {len(self.images)} images")
        if self.outcomes is not None and len(self.outcomes) != len(self.images):
            raise ValueError(f"{self.call}: {len(self.outcomes)} outcomes for {len(self.images)} images")


@dataclass(frozen=True)
class CallSpec:
    """How one call is prompted, parsed and defaulted."""

    result_type: type[Result]
    """The dataclass the call returns."""
    fields: Callable[[Query], dict[str, Any]]
    """Template field values for a query."""
    parse: Callable[[str, Query], dict[str, Any]]
    """Result fields from a reply; raises :class:`~pwtf.vlm.parsers.ParseError`."""
    fallback: Callable[[Query], dict[str, Any]]
    """Result fields recorded when no valid answer could be had."""


def _numbered(items: Sequence[str]) -> str:
    return "\n".join(f"{i}. {s}" for i, s in enumerate(items, 1))


def _allowed_views(q: Query) -> list[str]:
    return [v for v in q.names if v != q.forbidden]


def _forbidden_note(q: Query) -> str:
    if q.forbidden is None:
        return ""
    return f" The {q.forbidden} view was used in the previous step: choose a different view."


def _parse_subspace(text: str, q: Query) -> dict[str, Any]:
    rotate = parsers.parse_yes_no(text, "Rotation Needed")
    fingers = parsers.parse_yes_no(text, "Finger Movement Needed")
    closed = parsers.parse_yes_no(text, "Keep Gripper Closed")
    return {
        "lock_rotation": not rotate,
        "lock_fingers": not fingers,
        "fingers_closed": closed and not fingers,
    }


CALLS: dict[str, CallSpec] = {
    "list_movable_objects": CallSpec(
        ObjectList,
        lambda q: {"instruction": q.instruction},
        lambda t, q: {
            "movable": parsers.parse_names(t, "Objects"),
            "targets": parsers.parse_names(t, "Targets"),
        },
        lambda q: {"movable": [], "targets": []},
    ),
    "pick_candidate": CallSpec(
        CandidatePick,
        lambda q: {"name": q.name, "n": len(q.images)},
        lambda t, q: {"index": parsers.parse_optional_index(t, "Candidate", len(q.images), "candidate")},
        lambda q: {"index": None},
    ),
    "decompose": CallSpec(
        Subtasks,
        lambda q: {"instruction": q.instruction},
        lambda t, q: {"items": parsers.parse_subgoals(t, "Sub Goals")},
        lambda q: {"items": [q.instruction]},
    ),
    "current_subtask": CallSpec(
        SubtaskChoice,
        lambda q: {"instruction": q.instruction, "subtasks": _numbered(q.options), "n": len(q.options)},
        lambda t, q: {"index": parsers.parse_index(t, "Current Stage", len(q.options), "stage")},
        lambda q: {"index": 0},
    ),
    "choose_view": CallSpec(
        ViewChoice,
        lambda q: {
            "instruction": q.instruction,
            "subtask": q.subtask,
            "views": ", ".join(q.names),
            "forbidden_note": _forbidden_note(q),
        },
        lambda t, q: {"name": parsers.parse_view(t, "Best View", q.names, q.forbidden)},
        lambda q: {"name": _allowed_views(q)[0]},
    ),
    "action_subspace": CallSpec(
        ActionSubspace,
        lambda q: {"instruction": q.instruction},
        _parse_subspace,
        lambda q: {"lock_rotation": False, "lock_fingers": False, "fingers_closed": False},
    ),
    "pick_best": CallSpec(
        BestPick,
        lambda q: {"instruction": q.instruction, "subtask": q.subtask, "n": len(q.images)},
        lambda t, q: {"index": parsers.parse_index(t, "Best Result", len(q.images), "future result")},
        lambda q: {"index": 0},
    ),
    "confirm_grasp": CallSpec(
        Confirmation,
        lambda q: {"instruction": q.instruction, "subtask": q.subtask},
        lambda t, q: {"yes": parsers.parse_yes_no(t, "Satisfied")},
        lambda q: {"yes": False},
    ),
    "confirm_release": CallSpec(
        Confirmation,
        lambda q: {"instruction": q.instruction, "subtask": q.subtask},
        lambda t, q: {"yes": parsers.parse_yes_no(t, "Satisfied")},
        lambda q: {"yes": False},
    ),
    "judge_success": CallSpec(
        Verdict,
        lambda q: {"instruction": q.instruction},
        lambda t, q: {"success": parsers.parse_yes_no(t, "Satisfied")},
        lambda q: {"success": False},
    ),
}


def template_for(query: Query) -> PromptTemplate:
    """The prompt template of ``query.call``."""
    return load_template(query.call)


def build_messages(query: Query, template: PromptTemplate | None = None) -> list[dict[str, Any]]:
    """Chat messages for ``query``: the rendered prompt, then each image after its label.

    Images stay arrays here (``{"type": "image", "image": array}``); a backend turns them into
    its wire format (e.g. PNG data URLs) when sending.
    """
    template = template or template_for(query)
    content: list[dict[str, Any]] = [
        {"type": "text", "text": template.render(**CALLS[query.call].fields(query))}
    ]
    for i, image in enumerate(query.images):
        name = query.names[i] if query.names else ""
        content.append({"type": "text", "text": template.label(i, name)})
        content.append({"type": "image", "image": image})
    return [{"role": "user", "content": content}]


def _canonical_part(part: Any) -> Any:
    if not isinstance(part, dict):
        return part
    kind = part.get("type")
    if kind == "image":
        arr = check_image(part["image"])
    elif kind == "image_url":
        url = part["image_url"]["url"] if isinstance(part["image_url"], dict) else part["image_url"]
        arr = decode_data_url(url)
    else:
        return part
    return {"type": "image", "sha256": pixel_hash(arr), "shape": list(arr.shape)}


def canonical_messages(messages: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """``messages`` with every image (array or data URL) replaced by its pixel hash and shape."""
    out = []
    for message in messages:
        content = message.get("content")
        if isinstance(content, list):
            content = [_canonical_part(p) for p in content]
        out.append({**message, "content": content})
    return out


def canonical_request(
    *,
    backend: str,
    model: str,
    template: PromptTemplate,
    messages: Sequence[dict[str, Any]],
    temperature: float | None,
    max_tokens: int | None,
    seed: int | None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The request as a JSON-ready dict: what the cache key is computed from."""
    req = {
        "backend": backend,
        "model": model,
        "template": {"name": template.name, "version": template.version},
        "messages": canonical_messages(messages),
        "temperature": temperature,
        "max_tokens": max_tokens,
        "seed": seed,
    }
    if extra:
        req["extra"] = extra
    return req


def request_key(request: dict[str, Any]) -> str:
    """sha256 (hex) of the canonical JSON of ``request``."""
    text = json.dumps(request, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
