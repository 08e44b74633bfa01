"""Before/after table of the segment stage's naming: the same meshes through two versions of the code.

    python bench/segment_ci_scenes.py --before WS --before-logs DIR --after WS --after-logs DIR
        [--out FILE] [--note TEXT]

``--after``: a workspace where ``segment``, ``twin`` and ``twin_metrics`` ran on scenes (their
output, or a ``dvc repro`` log, in ``DIR/<scene>.after.log``; the scenes: the ``END <scene>``
lines of ``DIR/runner.log`` or ``DIR/after_runner.log``). ``--before``: a workspace where the same ran with other code on the
same meshes (``DIR/<scene>.repro.log``); a scene without that log was not rerun there (``=``:
the same code path, e.g. the after code named every object the old way). One row per object each
scene's segment config names (movable first, then targets): how it was found (``point`` = the
candidate nearest its click, ``grown`` = grown from the click because no candidate lay near it,
``enclosed`` = named by its footprint with its floor added; or the stage's error) and its F-score
at 5 mm from ``twin_metrics`` (``–`` where no twin); ``labels``: whether both runs'
``labels.npz`` label the faces alike. Prints Markdown and writes ``--out``.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import yaml


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def names_of(ws: Path, scene: str) -> list[tuple[str, str]]:
    """(name, role) of the objects the scene's resolved segment config names."""
    cfg = yaml.safe_load((ws / "data/config" / scene / "segment.yaml").read_text())["segment"]
    movable = list(dict.fromkeys(cfg.get("movable") or []))
    targets = [t for t in dict.fromkeys(cfg.get("targets") or []) if t not in movable]
    return [(n, "movable") for n in movable] + [(n, "target") for n in targets]


def stage_error(log: Path, stage: str) -> str | None:
    """The ``[stage] ...`` message of a failed stage in a log, or None."""
    if not log.is_file():
        return None
    text = log.read_text(errors="replace")
    failed = f"failed to reproduce '{stage}@" in text or f"FAILED {stage}" in text
    if not failed:
        return None
    msgs = re.findall(rf"^\[{stage}\] (.*)$", text, re.M)
    bad = [m for m in msgs if "objects:" not in m and ": fscore" not in m]
    return (bad or msgs or ["failed"])[-1]


def state(ws: Path, log: Path, scene: str) -> dict:
    """name -> {found, f} for one workspace's run of one scene."""
    out = {}
    seg_err = stage_error(log, "segment")
    twin_err = stage_error(log, "twin")
    objs = _json(ws / "data/segment" / scene / "objects.json") if not seg_err else None
    tm = _json(ws / "data/twin_metrics" / scene / "metrics.json") if not (seg_err or twin_err) else None
    naming = {o["name"]: o.get("naming", {}) for o in (objs or {}).get("objects", [])}
    for name, _ in names_of(ws, scene):
        if seg_err:
            found = f"no: `{seg_err}`" if f"'{name}'" in seg_err else "(segment failed on another name)"
        elif name in naming:
            how = naming[name]
            found = (
                "grown" if how.get("grown") else "enclosed" if how.get("enclosed") else how.get("how", "?")
            )
            found += f" {100 * how.get('distance_m', 0.0):.1f} cm"
            if how.get("grown"):
                found += f" ({how['grown']['faces']} faces)"
            if how.get("enclosed"):
                found += f" (floor {how['enclosed']['floor_faces']} faces)"
        else:
            found = "–"
        f = ((tm or {}).get("objects", {}).get(name) or {}).get("fscore_5mm")
        out[name] = {"found": found, "f": "–" if f is None else f"{f:.2f}"}
        if twin_err and not seg_err:
            out[name]["f"] = f"twin failed: `{twin_err}`"
    return out


def same_labels(before: Path, after: Path, scene: str) -> str:
    """Whether both workspaces' segment outputs label the scene mesh's faces alike."""
    import numpy as np

    paths = [ws / "data/segment" / scene / "labels.npz" for ws in (before, after)]
    if not all(p.is_file() for p in paths):
        return "–"
    a, b = (np.load(p)["face"] for p in paths)
    if a.shape != b.shape:
        return "other mesh"
    return "identical" if np.array_equal(a, b) else f"{int((a != b).sum())} faces differ"


def finished(logs: Path) -> set[str]:
    """Scenes with an ``END <scene>`` line in ``logs/runner.log`` or ``logs/after_runner.log``."""
    out = set()
    for log in (logs / "runner.log", logs / "after_runner.log"):
        if log.is_file():
            out |= set(re.findall(r"^END (\S+)", log.read_text(), re.M))
    return out


def table(before: Path, before_logs: Path, after: Path, after_logs: Path) -> tuple[str, dict]:
    rows = [
        "| scene | object | role | found before | F@5mm before | found after | F@5mm after | labels |",
        "|---|---|---|---|---|---|---|---|",
    ]
    counts = {"scenes": 0, "failed_before": 0, "failed_after": 0, "same_path": 0}
    for scene in sorted(finished(after_logs)):
        alog = after_logs / f"{scene}.after.log"
        if not alog.is_file() or not (after / "data/config" / scene / "segment.yaml").is_file():
            continue
        counts["scenes"] += 1
        a = state(after, alog, scene)
        blog = before_logs / f"{scene}.repro.log"
        b = state(before, blog, scene) if blog.is_file() else None
        failed_a = bool(stage_error(alog, "segment") or stage_error(alog, "twin"))
        counts["failed_after"] += failed_a
        if b is None:
            counts["same_path"] += 1
            counts["failed_before"] += failed_a
            same = "same code path"
        else:
            counts["failed_before"] += bool(stage_error(blog, "segment") or stage_error(blog, "twin"))
            same = same_labels(before, after, scene)
        for name, role in names_of(after, scene):
            bb = b[name] if b else {"found": "=", "f": "="}
            rows.append(
                f"| {scene} | {name} | {role} | {bb['found']} | {bb['f']} | {a[name]['found']} "
                f"| {a[name]['f']} | {same} |"
            )
    return "\n".join(rows) + "\n", counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=True)
    ap.add_argument("--before-logs", type=Path, required=True)
    ap.add_argument("--after", type=Path, required=True)
    ap.add_argument("--after-logs", type=Path, required=True)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--note", default="")
    args = ap.parse_args(argv)
    body, counts = table(args.before, args.before_logs, args.after, args.after_logs)
    head = (
        f"{counts['scenes']} scenes; failed at segment or twin: {counts['failed_before']} before, "
        f"{counts['failed_after']} after. {counts['same_path']} scenes were not rerun before: the "
        "current code named every object the old way there (no candidate grown, no floor added), "
        "the same code path (`=`).\n"
    )
    text = (args.note.strip() + "\n\n" if args.note else "") + head + "\n" + body
    print(text)
    if args.out:
        from pwtf.io import write_text

        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
