"""Response cache around any critic.

Key: sha256 of the canonical request (backend, model, template name and version, messages with
every image replaced by the sha256 of its decoded pixels and its shape, temperature, max_tokens,
seed; see :func:`pwtf.vlm.request.canonical_request`). One JSON file per answer, at
``<folder>/<key[:2]>/<key>.json``, holding the canonical request, the typed result and the
backend's record of the exchange (replies, retries). Files are written to a temporary name and
renamed, so concurrent processes never see half a file; two writers of one key write equivalent
content. Nothing is pickled and no secret is stored.

Modes: ``read_write`` (answer from the cache, ask the backend on a miss and store the answer),
``replay`` (never ask: a miss raises :class:`~pwtf.vlm.errors.CacheMissError` naming the
template and request) and ``off`` (pass-through). An answer that was a fallback is stored too, so
replay reproduces an episode, but ``read_write`` asks again instead of reusing it.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

from pwtf.io import dumps
from pwtf.vlm.base import BaseCritic, Record
from pwtf.vlm.errors import CacheMissError
from pwtf.vlm.protocol import Result, result_from_json, result_to_json
from pwtf.vlm.request import Query

log = logging.getLogger(__name__)

CACHE_MODES = ("read_write", "replay", "off")


class ResponseCache:
    """JSON files keyed by request hash, sharded by the first two hex digits."""

    def __init__(self, folder: str | os.PathLike, mode: str = "read_write") -> None:
        if mode not in CACHE_MODES:
            raise ValueError(f"cache mode must be one of {CACHE_MODES}, not {mode!r}")
        self.folder = Path(folder)
        self.mode = mode

    def path_for(self, key: str) -> Path:
        """Where the answer to request ``key`` is (or would be) stored."""
        return self.folder / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored entry for ``key``, or ``None``; an unreadable file counts as missing."""
        path = self.path_for(key)
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, json.JSONDecodeError) as exc:
            log.warning("ignoring unreadable cache file %s: %s", path, exc)
            return None

    def put(self, key: str, entry: dict[str, Any]) -> Path:
        """Store ``entry`` for ``key`` atomically (temporary file in the shard, then rename)."""
        path = self.path_for(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{key[:16]}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(dumps(entry))
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def keys(self) -> list[str]:
        """Keys of every stored entry."""
        return sorted(p.stem for p in self.folder.glob("??/*.json"))


class CachedCritic(BaseCritic):
    """``inner`` with answers served from / stored in ``cache``. Keeps ``inner``'s name."""

    def __init__(self, inner: BaseCritic, cache: ResponseCache) -> None:
        super().__init__()
        self.inner = inner
        self.cache = cache
        self.critic_name = inner.critic_name
        self.backend = inner.backend
        self.model = inner.model
        self.concurrency = inner.concurrency

    def __repr__(self) -> str:
        return f"CachedCritic({self.inner!r}, folder={str(self.cache.folder)!r}, mode={self.cache.mode!r})"

    def canonical_request(self, query: Query) -> dict[str, Any]:
        return self.inner.canonical_request(query)

    def usage(self) -> dict[str, int]:
        return dict(Counter(self.inner.usage()) + Counter(super().usage()))

    def answer(self, query: Query, key: str) -> tuple[Result, Record]:
        mode = self.cache.mode
        if mode == "off":
            return self.inner.answer(query, key)
        path = self.cache.path_for(key)
        entry = self.cache.get(key)
        if entry is not None:
            result = result_from_json(entry["result"])
            if mode == "replay" or not result.fallback:
                self.count(cache_hits=1)
                return result, {"cached": True, "cache_file": str(path)}
        if mode == "replay":
            raise self._miss(query, key, path)
        self.count(cache_misses=1)
        result, record = self.inner.answer(query, key)
        stored = result_to_json(result) | {"request_hash": key}
        request = self.canonical_request(query)
        self.cache.put(
            key,
            {
                "key": key,
                "critic": self.critic_name,
                "call": query.call,
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "request": request,
                "result": stored,
                "record": record,
            },
        )
        return result, {**record, "cached": False, "cache_file": str(path)}

    def _miss(self, query: Query, key: str, path: Path) -> CacheMissError:
        request = self.canonical_request(query)
        t = request["template"]
        return CacheMissError(
            f"replay mode: no cached answer for call {query.call!r} (template {t['name']} version {t['version']}, "
            f"backend {request['backend']}, model {request['model']!r}, request {key})",
            path=str(path),
            fix="run once with cache mode read_write against a live server; if the template version, model or "
            "sampling settings changed since the cache was filled, the old answers no longer apply",
        )
