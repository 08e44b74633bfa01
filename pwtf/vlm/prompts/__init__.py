"""Versioned prompt templates, one file per critic call.

A template file is a small header (``key: value`` lines), a line ``---``, then the prompt body in
the paper's skeleton: ``Input:``, ``Instruction:``, ``Reasoning:``, ``Output:`` sections, the output
section ending with the fixed answer tag(s). Header keys:

* ``name``: the call the template serves (equals the file stem),
* ``version``: an integer; bump it whenever the wording changes. It is part of the cache key, so
  answers cached for the old wording are never returned for the new one,
* ``answer_tags``: comma-separated tags the parser looks for (e.g. ``Best Result``),
* ``image_label``: the text placed before each image; ``{i}`` is its 1-based number and ``{name}``
  its name (views),
* ``fields``: comma-separated placeholders the body uses (``{instruction}``, ...).
"""

from __future__ import annotations

import functools
import string
from dataclasses import dataclass
from importlib import resources
from typing import Any

SECTIONS = ("Input:", "Instruction:", "Reasoning:", "Output:")


class TemplateError(ValueError):
    """A prompt file is malformed, or rendering it lacked a field."""


@dataclass(frozen=True)
class PromptTemplate:
    """One parsed prompt file."""

    name: str
    """Call name, equal to the file stem."""
    version: int
    """Wording version; part of the cache key."""
    answer_tags: tuple[str, ...]
    """Fixed answer tags the reply must contain, e.g. ``("Best Result",)``."""
    image_label: str
    """Label text before each image; may use ``{i}`` (1-based) and ``{name}``."""
    fields: tuple[str, ...]
    """Placeholders the body uses."""
    body: str
    """The prompt text with placeholders."""

    def render(self, **values: Any) -> str:
        """The prompt text with every declared field filled in; extra values are ignored."""
        missing = [f for f in self.fields if f not in values]
        if missing:
            raise TemplateError(f"prompt {self.name!r} v{self.version}: missing fields {missing}")
        return self.body.format(**{f: values[f] for f in self.fields})

    def label(self, i: int, name: str = "") -> str:
        """Label of the ``i``-th image (0-based ``i``; labels count from 1)."""
        return self.image_label.format(i=i + 1, name=name)


def _placeholders(text: str) -> set[str]:
    return {fname for _, fname, _, _ in string.Formatter().parse(text) if fname}


def parse_template(text: str, name: str) -> PromptTemplate:
    """Parse a template file's text; raises :class:`TemplateError` with the reason."""
    head, sep, body = text.partition("\n---\n")
    if not sep:
        raise TemplateError(f"prompt {name!r}: no '---' line between header and body")
    meta: dict[str, str] = {}
    for line in head.strip().splitlines():
        key, colon, value = line.partition(":")
        if not colon:
            raise TemplateError(f"prompt {name!r}: header line without ':': {line!r}")
        meta[key.strip()] = value.strip()
    for key in ("name", "version", "answer_tags", "image_label", "fields"):
        if key not in meta:
            raise TemplateError(f"prompt {name!r}: header lacks {key!r}")
    if meta["name"] != name:
        raise TemplateError(f"prompt file {name!r} declares name {meta['name']!r}")
    try:
        version = int(meta["version"])
    except ValueError as exc:
        raise TemplateError(f"prompt {name!r}: version must be an integer") from exc
    fields = tuple(f.strip() for f in meta["fields"].split(",") if f.strip())
    tags = tuple(t.strip() for t in meta["answer_tags"].split(",") if t.strip())
    body = body.strip() + "\n"
    used = _placeholders(body)
    if used != set(fields):
        raise TemplateError(f"prompt {name!r}: body uses {sorted(used)} but header declares {sorted(fields)}")
    positions = [body.find(s) for s in SECTIONS]
    if min(positions) < 0 or positions != sorted(positions):
        raise TemplateError(f"prompt {name!r}: body needs sections {SECTIONS} in this order")
    output = body[positions[-1] :]
    for tag in tags:
        if f"{tag}:" not in output:
            raise TemplateError(f"prompt {name!r}: Output section does not show the tag '{tag}:'")
    return PromptTemplate(name, version, tags, meta["image_label"], fields, body)


@functools.cache
def load_template(name: str) -> PromptTemplate:
    """The packaged template ``<name>.txt``."""
    path = resources.files(__package__).joinpath(f"{name}.txt")
    if not path.is_file():
        raise TemplateError(f"no prompt template named {name!r} in {__package__}")
    return parse_template(path.read_text(encoding="utf-8"), name)


def template_names() -> list[str]:
    """Names of all packaged templates."""
    return sorted(p.name[:-4] for p in resources.files(__package__).iterdir() if p.name.endswith(".txt"))
