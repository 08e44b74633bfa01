"""Errors of the VLM layer; both are :class:`~pwtf.io.StageError` so the CLI shows a fix."""

from __future__ import annotations

from pwtf.io import StageError


class VLMError(StageError):
    """A VLM request could not be answered (server unreachable, refused, or misconfigured)."""

    def __init__(self, message: str, path: str | None = None, fix: str | None = None):
        super().__init__("vlm", message, path, fix)


class CacheMissError(VLMError):
    """Replay mode found no cached answer for a request."""
