"""Generate a task's ground-truth world for a seed: assets, layout, settling, world.json."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from pwtf import board as board_mod
from pwtf import schemas
from pwtf.io import StageError
from pwtf.schemas import BoardInfo, RobotSpec, World
from pwtf.synth import world as W


@dataclass
class SceneConfig:
    """What world to build (conf/scene/<scene>.yaml)."""

    task: str = "cucumber_basket"
    """Registered task name (see pwtf.tasks.known_tasks())."""
    seed: int = 0
    """Layout, textures and physical parameters all derive from this (>= 0)."""
    distractors: int = 0
    """Extra objects on the table that the task does not involve."""
    instruction: str = ""
    """Overrides the task's instruction in world.json when not empty."""
    board_cols: int = 7
    """Chessboard inner corners along x."""
    board_rows: int = 6
    """Chessboard inner corners along y (parity must differ from board_cols)."""
    board_square_m: float = 0.04
    """Square size, metres; 0.04 or more lets OpenCV find the board at 320x240."""
    table_size: tuple[float, float] = (1.2, 0.9)
    """Table top (x, y) extent, metres."""

    def board_spec(self) -> board_mod.BoardSpec:
        return board_mod.BoardSpec(self.board_cols, self.board_rows, self.board_square_m)


def check_config(cfg: SceneConfig) -> None:
    from pwtf.tasks import get_task

    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, (int, np.integer)) or cfg.seed < 0:
        raise StageError(
            "scan",
            f"scene.seed must be a non-negative integer, got {cfg.seed!r}",
            None,
            "set scene.seed to 0, 1, 2, ...",
        )
    if (
        isinstance(cfg.distractors, bool)
        or not isinstance(cfg.distractors, (int, np.integer))
        or cfg.distractors < 0
    ):
        raise StageError("scan", f"scene.distractors must be a non-negative integer, got {cfg.distractors!r}")
    get_task(cfg.task)
    try:
        cfg.board_spec()
    except ValueError as exc:
        raise StageError("scan", f"scene.board_*: {exc}") from exc


def generate_world(cfg: SceneConfig, root: Path) -> tuple[World, dict]:
    """Write assets under ``root``/objects, settle the layout, save ``root``/world.json.

    Returns the world (poses after settling) and settle statistics.
    """
    from pwtf.tasks import get_task

    check_config(cfg)
    t0 = time.perf_counter()
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    task = get_task(cfg.task)
    # Separate streams so adding distractors does not change the task objects' textures.
    seeds = np.random.SeedSequence([int(cfg.seed), 7301]).spawn(2)
    rng_table, rng_task = (np.random.default_rng(s) for s in seeds)
    assets = W.AssetWriter(root)
    spec = cfg.board_spec()
    table = W.make_table(assets, rng_table, cfg.table_size)
    board = W.make_board(assets, spec)
    x0, x1, y0, y1 = spec.extent()
    layout = task.build(rng_task, int(cfg.distractors), assets, keep_out=[(x0, x1, y0, y1)])
    world = World(
        task=task.name,
        seed=int(cfg.seed),
        instruction=task.instruction,
        objects=[table, board] + layout.objects,
        robot=RobotSpec(base_pose=W.ROBOT_BASE),
        board=BoardInfo(spec.inner_cols, spec.inner_rows, spec.square_m),
        regions=layout.regions,
        goal=layout.goal,
        table_size=list(cfg.table_size),
    )
    t_build = time.perf_counter() - t0
    cid = W.new_client()
    try:
        lw = W.build_world(world, cid, robot=False, base_dir=root)
        stats = W.settle(lw)
        W.update_poses(lw)
    finally:
        p.disconnect(cid)
    schemas.save(root / "world.json", world, stage="scan")
    stats.update(build_s=t_build, settle_s=time.perf_counter() - t0 - t_build)
    return world, stats
