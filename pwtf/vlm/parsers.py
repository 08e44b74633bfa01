"""Strict parsers for the fixed answer tags.

Each parser looks for the **last** line that starts with its tag (markdown emphasis such as
``**Best Result:** 3`` is tolerated), checks the value strictly and raises :class:`ParseError`
with a message that says what was expected; that message is sent back to the VLM on a re-ask.
Indices returned are 0-based; answers are 1-based.
"""

from __future__ import annotations

import re
from collections.abc import Sequence


class ParseError(ValueError):
    """The reply lacks the answer tag or its value is not acceptable."""


_STRIP_CHARS = str.maketrans("", "", "*`_")


def _clean(line: str) -> str:
    return line.translate(_STRIP_CHARS).strip().lstrip("#>- \t").strip()


def tag_values(text: str | None, tag: str) -> list[str]:
    """Values of every line of ``text`` that starts with ``tag:`` (case-insensitive), in order."""
    if not text:
        return []
    pattern = re.compile(rf"^{re.escape(tag)}\s*:\s*(.*)$", re.IGNORECASE)
    values = []
    for line in text.splitlines():
        m = pattern.match(_clean(line))
        if m:
            values.append(m.group(1).strip())
    return values


def last_value(text: str | None, tag: str, form: str) -> str:
    """The value of the last ``tag:`` line; ``form`` describes the expected line for the error."""
    values = tag_values(text, tag)
    if not values:
        raise ParseError(f"the reply has no line starting with '{tag}:'; end it with the line '{form}'")
    return values[-1]


def _trim(value: str) -> str:
    return value.strip().strip("\"'").rstrip(".!").strip()


def parse_index(text: str | None, tag: str, n: int, label: str = "") -> int:
    """``tag: k`` with ``1 <= k <= n``; returns ``k - 1``. ``label`` allows ``tag: <label> k``."""
    form = f"{tag}: k (k from 1 to {n})"
    value = _trim(last_value(text, tag, form))
    prefix = rf"(?:{re.escape(label)}\s*)?" if label else ""
    m = re.fullmatch(rf"{prefix}(\d+)", value, re.IGNORECASE)
    if not m:
        raise ParseError(f"'{tag}: {value}' is not a single number; end with the line '{form}'")
    k = int(m.group(1))
    if not 1 <= k <= n:
        raise ParseError(f"'{tag}: {k}' is out of range; k must be from 1 to {n}")
    return k - 1


def parse_optional_index(text: str | None, tag: str, n: int, label: str = "") -> int | None:
    """Like :func:`parse_index`, but ``tag: none`` returns ``None``."""
    values = tag_values(text, tag)
    if values and _trim(values[-1]).lower() == "none":
        return None
    try:
        return parse_index(text, tag, n, label)
    except ParseError as exc:
        raise ParseError(f"{exc} (or '{tag}: none')") from None


def parse_yes_no(text: str | None, tag: str) -> bool:
    """``tag: Yes`` or ``tag: No`` (any case)."""
    form = f"{tag}: Yes' or '{tag}: No"
    value = _trim(last_value(text, tag, form)).lower()
    if value not in ("yes", "no"):
        raise ParseError(f"'{tag}: {value}' is neither Yes nor No; end with the line '{form}'")
    return value == "yes"


def parse_view(text: str | None, tag: str, views: Sequence[str], forbidden: str | None = None) -> str:
    """``tag: <name>`` with a name from ``views`` (case-insensitive, a trailing 'view' allowed)
    other than ``forbidden``; returns the name as spelled in ``views``."""
    allowed = [v for v in views if v != forbidden]
    form = f"{tag}: name' with name one of {', '.join(allowed)}"
    value = _trim(last_value(text, tag, form)).lower()
    value = re.sub(r"\s+view$", "", value).strip()
    by_lower = {v.lower(): v for v in views}
    if value not in by_lower:
        raise ParseError(f"'{tag}: {value}' is not one of the views; end with the line '{form}'")
    name = by_lower[value]
    if name == forbidden:
        raise ParseError(
            f"the {name} view was used in the previous step and may not be chosen again; '{form}'"
        )
    return name


def parse_names(text: str | None, tag: str) -> list[str]:
    """``tag: a, b, c`` or ``tag: none``; names are trimmed, lower-cased duplicates dropped."""
    form = f"{tag}: name, name' or '{tag}: none"
    value = last_value(text, tag, form).strip()
    if _trim(value).lower() in ("none", "nothing", "n/a", ""):
        return []
    names: list[str] = []
    for part in re.split(r"[,;]", value):
        name = _trim(part)
        if not name or len(name) > 60 or not re.search(r"[A-Za-z]", name):
            raise ParseError(f"'{tag}: {value}' has an empty or implausible name {part!r}; '{form}'")
        if name.lower() not in (n.lower() for n in names):
            names.append(name)
    return names


def parse_subgoals(text: str | None, tag: str = "Sub Goals") -> list[str]:
    """``tag: 1. step 2. step ...``; the numbered items may also follow, one per line, on the
    next lines (the list ends at the first line that does not start with a number).

    Numbers must run 1, 2, 3, ... without gaps; every item must be non-empty.
    """
    form = f"{tag}: 1. first step 2. second step ..."
    lines = (text or "").splitlines()
    pattern = re.compile(rf"^{re.escape(tag)}\s*:\s*(.*)$", re.IGNORECASE)
    start = None
    for i, line in enumerate(lines):
        m = pattern.match(_clean(line))
        if m:
            start, first = i, m.group(1)
    if start is None:
        raise ParseError(f"the reply has no line starting with '{tag}:'; end it with '{form}'")
    more = []
    for line in lines[start + 1 :]:  # a list continued on the next lines, one step per line
        if not re.match(r"^\d+[.)]\s", _clean(line)):
            break
        more.append(_clean(line))
    rest = " ".join([first, *more])
    parts = re.split(r"(?:^|\s)(\d+)[.)]\s+", " " + rest)
    numbers, items = parts[1::2], parts[2::2]
    if not items or parts[0].strip():
        raise ParseError(f"'{tag}:' must be followed by numbered steps; '{form}'")
    if [int(n) for n in numbers] != list(range(1, len(items) + 1)):
        raise ParseError(f"sub goals must be numbered 1, 2, 3, ... without gaps; '{form}'")
    steps = [_trim(item) for item in items]
    if any(not s for s in steps):
        raise ParseError(f"a sub goal is empty; '{form}'")
    return steps
