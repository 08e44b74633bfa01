"""The score stage's entry point: execute, judge, write metrics.json and report.html."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

from pwtf import schemas
from pwtf.io import atomic_path, dumps
from pwtf.score import media
from pwtf.score.execute import STAGE, ScoreConfig, ScoreResult, data_layout, execute_in_world
from pwtf.score.report import ReportConfig, scene_report


def _data_root(episode_dir: Path, cfg: ScoreConfig) -> Path | None:
    return Path(cfg.data_root) if cfg.data_root else data_layout(episode_dir)[0]


def main(
    world_json,
    episode_dir,
    out_dir,
    cfg: ScoreConfig | Mapping | None = None,
    report_cfg: ReportConfig | None = None,
    scene: str = "",
) -> dict:
    """Score the episode in ``episode_dir`` in the ground truth ``world_json``.

    ``cfg`` is a :class:`ScoreConfig` or the stage's mapping (its ``report`` key, if any, a
    :class:`ReportConfig`). Writes ``out_dir`` as a whole, atomically: ``metrics.json`` (checked against
    ``schemas.check_metrics('score', ...)``), ``report.html`` (self-contained) and, when frames were
    recorded, ``execution.mp4`` (or ``execution.gif``). Returns the metrics. ``scene`` (the stage's
    scene name) overrides ``cfg.scene``: the episode and the twin must be of that scene. Input problems raise
    :class:`pwtf.io.StageError`; a failed trial is a metrics.json with ``success: false`` and its
    ``reason``.
    """
    if cfg is None or isinstance(cfg, Mapping):
        data = dict(cfg or {})
        rep = data.pop("report", None)
        if rep is not None and report_cfg is None:
            report_cfg = ReportConfig(**dict(rep))
        cfg = ScoreConfig.from_dict(data)
    if scene:
        cfg = dataclasses.replace(cfg, scene=scene)
    report_cfg = report_cfg or ReportConfig()
    result: ScoreResult = execute_in_world(world_json, episode_dir, cfg)
    metrics = result.metrics()
    schemas.check_metrics(STAGE, metrics, Path(out_dir) / "metrics.json")
    video = media.video(result.frames, report_cfg.video_fps) if result.frames else None
    page = scene_report(
        result,
        metrics,
        scene=cfg.scene or result.scene,
        data_root=_data_root(episode_dir, cfg),
        episode_dir=episode_dir,
        cfg=report_cfg,
        video=video,
    )
    with atomic_path(out_dir, STAGE) as tmp:
        tmp.mkdir(parents=True)
        (tmp / "metrics.json").write_text(dumps(metrics))
        (tmp / "report.html").write_text(page)
        if video is not None:
            ext = "mp4" if video[1] == "video/mp4" else "gif"
            (tmp / f"execution.{ext}").write_bytes(video[0])
    return metrics


def cli(argv=None) -> int:
    """python -m pwtf.score.stage WORLD_JSON EPISODE_DIR OUT_DIR [--scene S] [--set key=value ...]"""
    import argparse
    import json
    import sys

    from pwtf.io import StageError

    ap = argparse.ArgumentParser(prog="python -m pwtf.score.stage", description=__doc__)
    ap.add_argument("world_json")
    ap.add_argument("episode_dir")
    ap.add_argument("out_dir")
    ap.add_argument("--scene", default="")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="ScoreConfig fields, values as JSON (e.g. fidelity=false twin_json='\"t.json\"')",
    )
    args = ap.parse_args(argv)
    cfg = {}
    for kv in args.set:
        key, _, val = kv.partition("=")
        try:
            cfg[key] = json.loads(val)
        except json.JSONDecodeError:
            cfg[key] = val
    try:
        m = main(args.world_json, args.episode_dir, args.out_dir, cfg, scene=args.scene)
    except StageError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(
        f"[score] success={m['success']} twin_success={m['twin_success']} reason={m['reason'] or '-'} "
        f"-> {args.out_dir}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
