"""Atomic writes, stage errors and small JSON helpers shared by every stage.

Nothing half-written may land where DVC caches it: every output is written to a temporary
sibling and renamed into place, so a failed or interrupted stage leaves the previous good
outputs intact.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


class StageError(RuntimeError):
    """An error a user can act on: which stage, which file, what to do."""

    def __init__(self, stage: str, message: str, path: str | os.PathLike | None = None, fix: str | None = None):
        self.stage, self.path, self.fix = stage, (str(path) if path is not None else None), fix
        text = f"[{stage}] {message}"
        if path is not None:
            text += f"\n  file: {path}"
        if fix:
            text += f"\n  fix: {fix}"
        super().__init__(text)


def _json_default(obj: Any):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def dumps(data: Any) -> str:
    return json.dumps(data, indent=2, default=_json_default, allow_nan=False) + "\n"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, stage: str = "io") -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` only on success.

    Works for files and directories: whatever the caller creates at the temporary path
    replaces ``path`` as a whole.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StageError(stage, f"cannot create output folder: {exc}", path.parent,
                         "choose a writable output location or fix the folder's permissions") from exc
    if not os.access(path.parent, os.W_OK):
        raise StageError(stage, "output folder is not writable", path.parent,
                         "choose a writable output location or fix the folder's permissions")
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    target = tmp / path.name
    try:
        yield target
        if not target.exists():
            raise StageError(stage, "nothing was written", path)
        old = None
        if path.exists() or path.is_symlink():
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
        os.replace(target, path)
        if old is not None:
            shutil.rmtree(old) if old.is_dir() and not old.is_symlink() else old.unlink()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_text(path: str | os.PathLike, text: str, stage: str = "io") -> Path:
    with atomic_path(path, stage) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | os.PathLike, data: Any, stage: str = "io") -> Path:
    return write_text(path, dumps(data), stage)


def read_json(path: str | os.PathLike, stage: str = "io") -> Any:
    path = Path(path)
    if not path.is_file():
        raise StageError(stage, "required file is missing", path,
                         "run the stage that produces it first (dvc repro <stage>@<scene>)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise StageError(stage, f"not valid JSON: {exc}", path) from exc
