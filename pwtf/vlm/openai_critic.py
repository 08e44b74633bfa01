"""Critic backed by any OpenAI-compatible chat-completions server (GPT-4o, llama.cpp, vLLM, ...).

The ``openai`` package is imported only when the first request is sent, so ``import pwtf.vlm``
works without it. Retries (HTTP 408/409/429/5xx, timeouts, refused connections) use exponential
backoff done here, not by the client, so every attempt is counted and recorded. A reply whose
answer tag cannot be parsed is re-asked with the parser's complaint, up to ``max_reasks`` times;
then the call's default is returned with ``fallback=True``.

The API key is read from the environment variable named by ``api_key_env`` when the client is
made; it is never stored in the config, the cache, the transcript or any log message.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from dataclasses import dataclass
from typing import Any

from pwtf.vlm.base import BaseCritic, Record
from pwtf.vlm.errors import VLMError
from pwtf.vlm.images import png_data_url
from pwtf.vlm.parsers import ParseError
from pwtf.vlm.protocol import Result
from pwtf.vlm.request import CALLS, Query, build_messages

log = logging.getLogger(__name__)

RETRYABLE_STATUS = (408, 409, 429)


@dataclass
class OpenAIConfig:
    """Settings of the OpenAI-compatible backend (no secrets here: the key comes from the env)."""

    model: str = "gpt-4o"
    """Model name sent with every request (for llama.cpp / vLLM: the served model's name)."""
    base_url: str | None = None
    """Server root ending in ``/v1``, e.g. ``http://127.0.0.1:8080/v1``; ``None`` = OpenAI's API
    (or ``$OPENAI_BASE_URL`` if set)."""
    api_key_env: str = "OPENAI_API_KEY"
    """Name of the environment variable holding the API key. Local servers need none."""
    timeout_s: float = 60.0
    """Seconds one HTTP request may take before it is abandoned and retried."""
    max_retries: int = 4
    """Extra attempts after a timeout, refused connection, 408/409/429 or 5xx reply."""
    backoff_s: float = 1.0
    """Wait before the first retry; doubled for each further one."""
    backoff_max_s: float = 30.0
    """Upper bound on one wait (also caps a server's ``Retry-After``)."""
    max_tokens: int = 1024
    """Completion token limit per reply (the prompts ask for reasoning before the answer)."""
    max_tokens_param: str = "max_tokens"
    """Request field that carries ``max_tokens``: ``max_tokens`` or ``max_completion_tokens``
    (newer OpenAI models accept only the latter)."""
    temperature: float = 0.0
    """Sampling temperature."""
    seed: int | None = 0
    """Sampling seed sent to servers that honour it; ``None`` sends none."""
    concurrency: int = 4
    """Requests in flight at once in ``pick_best_many`` (one per candidate group)."""
    max_reasks: int = 5
    """Re-asks after an unparsable answer before the call's recorded default is used."""
    png_compress_level: int = 1
    """zlib level of the PNG images sent (0-9). Not part of the cache key: the key hashes pixels.
    1 is fast; higher levels shrink uploads by ~10 % at 2x the encoding time."""
    on_error: str = "raise"
    """After the retries are spent: ``raise`` a VLMError, or ``fallback`` to the call's default
    (recorded with ``fallback=True`` and the error in the transcript)."""

    def __post_init__(self) -> None:
        if self.on_error not in ("raise", "fallback"):
            raise ValueError(f"on_error must be 'raise' or 'fallback', not {self.on_error!r}")
        if self.max_tokens_param not in ("max_tokens", "max_completion_tokens"):
            raise ValueError(
                f"max_tokens_param must be max_tokens or max_completion_tokens, not {self.max_tokens_param!r}"
            )
        if not 0 <= self.png_compress_level <= 9:
            raise ValueError(f"png_compress_level must be 0..9, not {self.png_compress_level}")
        if self.max_retries < 0 or self.max_reasks < 0 or self.concurrency < 1:
            raise ValueError("max_retries and max_reasks must be >= 0 and concurrency >= 1")


def to_wire(messages: list[dict[str, Any]], compress_level: int = 1) -> list[dict[str, Any]]:
    """Messages with array images replaced by PNG data URLs (chat-completions format)."""
    out = []
    for message in messages:
        content = message["content"]
        if isinstance(content, list):
            content = [
                {"type": "image_url", "image_url": {"url": png_data_url(p["image"], compress_level)}}
                if p.get("type") == "image"
                else p
                for p in content
            ]
        out.append({**message, "content": content})
    return out


def _count_images(messages: list[dict[str, Any]]) -> int:
    return sum(
        1
        for m in messages
        if isinstance(m["content"], list)
        for p in m["content"]
        if p.get("type") == "image_url"
    )


class OpenAICritic(BaseCritic):
    """The VLM critic of the paper, speaking the chat-completions protocol."""

    critic_name = "openai"
    backend = "openai"

    def __init__(self, config: OpenAIConfig | None = None) -> None:
        super().__init__()
        self.config = config or OpenAIConfig()
        self.model = self.config.model
        self.concurrency = self.config.concurrency
        self._client_obj: Any = None
        self._client_lock = threading.Lock()

    def __repr__(self) -> str:
        return f"OpenAICritic(model={self.config.model!r}, base_url={self.config.base_url!r})"

    def request_params(self) -> dict[str, Any]:
        c = self.config
        return {"temperature": c.temperature, "max_tokens": c.max_tokens, "seed": c.seed}

    # -- client ---------------------------------------------------------------------------------
    def _client(self) -> Any:
        with self._client_lock:
            if self._client_obj is None:
                try:
                    import openai
                except ImportError as exc:
                    raise VLMError(
                        "the 'openai' package is not installed",
                        fix="pip install 'pwtf[openai]' (or pip install openai)",
                    ) from exc
                key = os.environ.get(self.config.api_key_env)
                if not key:
                    if self.config.base_url is None and not os.environ.get("OPENAI_BASE_URL"):
                        raise VLMError(
                            f"no API key: environment variable {self.config.api_key_env} is not set",
                            fix=f"export {self.config.api_key_env}=... or point base_url at a local server",
                        )
                    key = "no-key"  # local servers ignore it; the client insists on a value
                self._client_obj = openai.OpenAI(
                    api_key=key, base_url=self.config.base_url, timeout=self.config.timeout_s, max_retries=0
                )
            return self._client_obj

    def _redact(self, text: str) -> str:
        """``text`` with the API key (should a server echo it) masked; the key is not kept here."""
        key = os.environ.get(self.config.api_key_env)
        return text.replace(key, "***") if key else text

    # -- one HTTP exchange with retries ---------------------------------------------------------
    def _wait_s(self, attempt: int, exc: Exception | None) -> float:
        c = self.config
        wait = c.backoff_s * (2**attempt)
        response = getattr(exc, "response", None)
        retry_after = response.headers.get("retry-after") if response is not None else None
        if retry_after:
            try:
                wait = max(wait, float(retry_after))
            except ValueError:
                pass
        return min(wait, c.backoff_max_s)

    def complete(self, wire: list[dict[str, Any]]) -> tuple[str | None, dict[str, Any]]:
        """Send ``wire`` messages; return the reply text and a record of the attempts.

        Raises :class:`VLMError` when every attempt failed or the server refused the request.
        """
        client = self._client()  # raises a VLMError naming the fix if openai is missing
        import openai

        c = self.config
        kwargs = {
            "model": c.model,
            "messages": wire,
            "temperature": c.temperature,
            c.max_tokens_param: c.max_tokens,
        }
        if c.seed is not None:
            kwargs["seed"] = c.seed
        errors: list[str] = []
        last_exc: Exception | None = None
        n_images = _count_images(wire)
        for attempt in range(c.max_retries + 1):
            start = time.monotonic()
            self.count(requests=1, images=n_images)
            try:
                resp = client.chat.completions.create(**kwargs)
            except openai.APIStatusError as exc:
                last_exc = exc
                status = exc.status_code
                errors.append(self._redact(f"HTTP {status}: {exc.message}"[:300]))
                if status not in RETRYABLE_STATUS and status < 500:
                    raise self._failure(errors, retryable=False) from None
            except openai.APIConnectionError as exc:  # includes APITimeoutError
                last_exc = exc
                kind = "timeout" if isinstance(exc, openai.APITimeoutError) else "connection error"
                errors.append(self._redact(f"{kind} after {time.monotonic() - start:.2f} s: {exc}"[:300]))
            except (openai.APIError, ValueError) as exc:  # a 200 reply that is not a chat completion
                errors.append(self._redact(f"bad response ({type(exc).__name__}): {exc}"[:300]))
                raise self._failure(errors, retryable=False) from None
            else:
                usage = resp.usage
                tokens = {
                    "prompt_tokens": getattr(usage, "prompt_tokens", 0) or 0,
                    "completion_tokens": getattr(usage, "completion_tokens", 0) or 0,
                }
                self.count(**tokens, total_tokens=sum(tokens.values()))
                text = resp.choices[0].message.content if resp.choices else None
                return text, {"http_attempts": attempt + 1, "errors": errors, "usage": tokens}
            if attempt < c.max_retries:
                wait = self._wait_s(attempt, last_exc)
                log.warning(
                    "VLM request failed (%s); retry %d/%d in %.2f s",
                    errors[-1],
                    attempt + 1,
                    c.max_retries,
                    wait,
                )
                self.count(retries=1)
                time.sleep(wait)
        raise self._failure(errors, retryable=True)

    def _failure(self, errors: list[str], retryable: bool) -> VLMError:
        c = self.config
        where = c.base_url or os.environ.get("OPENAI_BASE_URL") or "the OpenAI API"
        tries = f"after {len(errors)} attempt(s)" if retryable else "(not retryable)"
        self.count(errors=1)
        return VLMError(
            f"model {c.model!r} at {where} did not answer {tries}: {errors[-1]}",
            fix="check that the server runs and serves this model (base_url, model), the API key variable "
            f"{c.api_key_env}, or raise timeout_s / max_retries",
        )

    # -- one critic call with re-asks -----------------------------------------------------------
    def answer(self, query: Query, key: str) -> tuple[Result, Record]:
        spec = CALLS[query.call]
        wire = to_wire(build_messages(query), self.config.png_compress_level)
        exchanges: list[dict[str, Any]] = []
        for ask in range(self.config.max_reasks + 1):
            t0 = time.monotonic()
            try:
                text, info = self.complete(wire)
            except VLMError as exc:
                if self.config.on_error == "raise":
                    raise
                exchanges.append({"ask": ask, "error": str(exc)})
                reason = f"fallback: the server failed: {exc}"
                return spec.result_type(
                    **spec.fallback(query), reasoning=reason, fallback=True
                ), self._record(exchanges)
            entry = {"ask": ask, "reply": text, **info, "seconds": round(time.monotonic() - t0, 3)}
            exchanges.append(entry)
            try:
                fields = spec.parse(text or "", query)
            except ParseError as exc:
                entry["parse_error"] = str(exc)
                if ask < self.config.max_reasks:
                    self.count(reasks=1)
                wire = wire + [
                    {"role": "assistant", "content": text or ""},
                    {
                        "role": "user",
                        "content": f"Your answer could not be used: {exc}. Reply again: keep the reasoning short and end with the required line.",
                    },
                ]
                continue
            return spec.result_type(**fields, reasoning=(text or "").strip()), self._record(exchanges)
        reason = f"fallback: no parsable answer after {len(exchanges)} replies; last problem: {exchanges[-1]['parse_error']}"
        return spec.result_type(**spec.fallback(query), reasoning=reason, fallback=True), self._record(
            exchanges
        )

    def _record(self, exchanges: list[dict[str, Any]]) -> Record:
        return {"model": self.config.model, "exchanges": exchanges}
