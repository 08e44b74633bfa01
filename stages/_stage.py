"""Shared plumbing for the thin stage scripts: parse `<scene>`, load the stage's resolved config,
print StageErrors as one clear message (exit 2) instead of a traceback."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

# `python stages/<stage>.py` puts stages/ first on sys.path, so an installed pwtf (an editable install
# of another clone sharing the venv, say) would win over this checkout's: a stage must run the code
# DVC hashed as its dependency, so this checkout's root goes first.
_ROOT = str(Path(__file__).resolve().parents[1])
if _ROOT not in sys.path[:2]:
    sys.path.insert(1, _ROOT)

from pwtf.config import load_stage_config, project_root  # noqa: E402
from pwtf.io import StageError  # noqa: E402
from pwtf.paths import ScenePaths  # noqa: E402


def run(stage: str, body: Callable, doc: str | None = None, argv=None) -> int:
    parser = argparse.ArgumentParser(prog=f"stages/{stage}.py", description=doc)
    parser.add_argument("scene", help="scene name (conf/scene/<scene>.yaml)")
    args = parser.parse_args(argv)
    paths = ScenePaths(args.scene, project_root() / "data")
    try:
        cfg = load_stage_config(paths.stage_config(stage), stage)
        summary = body(cfg, paths)
    except StageError as exc:
        print(exc, file=sys.stderr)
        return 2
    if summary:
        print(f"[{stage}] {args.scene}: {summary}")
    return 0
