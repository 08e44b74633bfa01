"""Table of the splat, mesh and twin_metrics stages' metrics over every scene of DVC workspaces.

    python bench/mesh_all_scenes.py WORKSPACE [WORKSPACE ...] [--out FILE] [--note TEXT]
        [--times LOG ...] [--commit SCENE=HASH ...] [--psnr DB] [--depth MM] [--chamfer MM]

Reads ``data/splat/<scene>/metrics.json``, ``data/mesh/<scene>/metrics.json`` and (where present)
``data/twin_metrics/<scene>/metrics.json`` of each workspace (the scenes listed in its
``pipeline.yaml``; a scene is taken from the first workspace that has its splat or mesh metrics,
and one that none has is reported as not run), and the profile from ``pipeline.yaml``. Each scene
is checked against the issue's targets for the default synthetic scenes (held-out PSNR >= 28 dB,
median depth error <= 4 mm, mesh chamfer <= 5 mm; ``--psnr``, ``--depth``, ``--chamfer`` change
them); the ``ci`` profile is not held to them by design (160 px, 300 steps) but is checked the
same way. The twin columns are the worst movable object's F-score@5 mm, volumetric IoU and
centroid error, as ``twin_metrics`` reports them (``targets.*.worst_movable``).

``--layouts`` regenerates each scene's world the way ``python -m pwtf.segment.scene_objects`` does
when it writes the clicks of ``conf/objects/<scene>.yaml`` (task, seed and distractors from
``conf/scene/<scene>.yaml``, every other scene setting at its default: a 4 cm chessboard) and
compares the task's objects' poses with the workspace's cached ``data/scenes/<scene>/gt/world.json``.
A scan whose layout differs (the ``ci`` profile's 5 cm board, ``scan.board_square_m``, changes the
keep-out area and so the layout) does not match its clicks, and its segmentation may name the
wrong thing or fail; the column ``click layout`` says ``same`` or which task object moved by how much.

``--logs DIR`` reads the runner's per-call logs (``DIR/<scene>.*.log``, the stdout of each
``dvc repro``) for the failing stage's own message (its ``[<stage>] ...`` line) in the failure list.

``--times`` reads runner logs' ``END <scene> rc=<rc> wall=<s>s [stages=a+b+...]`` lines: the exit
status and wall time of each ``dvc repro --single-item <stage>@<scene> ...`` call; the column
``ran`` lists the stages whose outputs exist; ``commit`` is the END line's ``commit=<hash>`` (where the
runner wrote one) of the scene's latest call that ran splat or mesh, ``?`` otherwise (``--commit
SCENE=HASH`` gives it for a scene no runner log covers). ``SSIM``, ``fit CPU s`` (the fit process's
CPU time, the honest figure on a loaded machine) and ``peak MB`` are the splat stage's. Prints the table as Markdown (one row per scene,
then min / median / max per column and profile, then the misses) and writes it to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
import yaml

TARGETS = {"psnr": 28.0, "depth": 4.0, "chamfer": 5.0}

# (key in a row, column header, format)
COLUMNS = [
    ("psnr", "PSNR dB", "{:.2f}"),
    ("psnr_raw", "PSNR raw dB", "{:.2f}"),
    ("psnr_plan", "PSNR plan views dB", "{:.2f}"),
    ("ssim", "SSIM", "{:.3f}"),
    ("depth", "depth err mm", "{:.2f}"),
    ("n_gauss", "Gaussians", "{:.0f}"),
    ("fit_s", "fit s", "{:.0f}"),
    ("fit_cpu", "fit CPU s", "{:.0f}"),
    ("peak_mb", "peak MB", "{:.0f}"),
    ("chamfer", "chamfer mm", "{:.2f}"),
    ("acc", "accuracy mm", "{:.2f}"),
    ("comp", "complete mm", "{:.2f}"),
    ("fscore", "worst F@5mm", "{:.2f}"),
    ("iou", "worst IoU", "{:.2f}"),
    ("centroid", "worst centroid mm", "{:.1f}"),
    ("wall", "repro s", "{:.0f}"),
]
STAGES = ["splat", "mesh", "segment", "twin", "twin_metrics", "twin_gt"]


def _yaml(path: Path) -> dict:
    return yaml.safe_load(path.read_text()) if path.is_file() else {}


def _json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def read_times(logs: list[Path]) -> dict[str, list[tuple[str, int, float, str | None]]]:
    """{scene: [(stages, rc, wall seconds, commit or None), ...]} from runner logs, in log order."""
    out: dict[str, list] = {}
    for log in logs:
        for line in Path(log).read_text().splitlines():
            m = re.match(r"END (\S+) rc=(\d+) wall=(\d+)s(?: stages=(\S+))?(?:.*? commit=(\w+))?", line)
            if m:
                out.setdefault(m.group(1), []).append(
                    (m.group(4) or "?", int(m.group(2)), float(m.group(3)), m.group(5))
                )
    return out


def _worst(tm: dict, key: str):
    """The worst movable object's value of ``key`` (twin_metrics' own summary, else over objects)."""
    t = tm.get("targets", {}).get(key)
    if t is not None:
        return t.get("worst_movable")
    vals = [o.get(key) for o in tm.get("objects", {}).values() if o.get(key) is not None]
    if not vals:
        return None
    return max(vals) if key == "centroid_error_mm" else min(vals)


def stage_errors(log_dir: Path | None, scene: str) -> list[str]:
    """The ``[stage] ...`` messages printed before 'failed to reproduce' in a scene's newest failing log."""
    if log_dir is None:
        return []
    out = []
    # the newest log that has a failure: an older call's message may be out of date
    for log in sorted(Path(log_dir).glob(f"{scene}.*.log"), key=lambda p: -p.stat().st_mtime):
        if out:
            break
        last = None
        for line in log.read_text(errors="replace").replace("\r", "\n").splitlines():
            if line.startswith("["):
                last = line.strip()
            elif line.startswith("ERROR: failed to reproduce") and last:
                out.append(last)
    return out


def layout_change(ws: Path, scene: str) -> str:
    """'same', or the task objects whose cached pose differs from the layout the clicks were written for."""
    import tempfile

    from pwtf.synth.scene import SceneConfig, generate_world

    sc = _yaml(ws / "conf" / "scene" / f"{scene}.yaml")
    old_path = ws / "data" / "scenes" / scene / "gt" / "world.json"
    if not sc or not old_path.is_file():
        return "?"
    seg = _yaml(ws / "data" / "config" / scene / "segment.yaml").get("segment", {})
    names = set(seg.get("movable") or []) | set(seg.get("targets") or [])
    cfg = SceneConfig(task=sc["task"], seed=int(sc.get("seed", 0)), distractors=int(sc.get("distractors", 0)))
    with tempfile.TemporaryDirectory() as td:
        generate_world(cfg, Path(td))
        new = json.loads((Path(td) / "world.json").read_text())
    old = json.loads(old_path.read_text())
    po = {o["name"]: np.asarray(o["pose"]["position"]) for o in old["objects"]}
    moved = []
    for o in new["objects"]:
        n = o["name"]
        if names and n not in names:
            continue
        if n not in po:
            moved.append(f"{n} new")
            continue
        d = 100 * float(np.linalg.norm(np.asarray(o["pose"]["position"]) - po[n]))
        if d > 0.5:
            moved.append(f"{n} {d:.1f} cm")
    return "moved: " + ", ".join(moved) if moved else "same"


def scene_row(ws: Path, scene: str, times: dict, targets: dict) -> dict:
    """One scene's figures and its misses against the targets."""
    d = ws / "data"
    row = {"scene": scene, "fail": [], "miss": []}
    row["ran"] = [st for st in STAGES if (d / st / scene).is_dir() and any((d / st / scene).iterdir())]
    calls = times.get(scene, [])
    if any(c[3] for c in calls):  # a runner that records commits reran the scene: its calls decide
        calls = [c for c in calls if c[3]]
    # the latest call of each stage group decides; a failure that a later call fixed is not reported
    last = {}
    row["commit"] = None  # the code of the latest call that ran splat or mesh
    for st, rc, wall, commit in calls:
        last[st] = (rc, wall)
        if commit and {"splat", "mesh"} & set(st.split("+")):
            row["commit"] = commit
    for st, (rc, _) in last.items():
        if rc:
            # dvc repro stops at the first failing stage: the first one up to the call's last
            # target (in pipeline order) without outputs; twin_gt needs only the scan
            asked = [x for x in st.split("+") if x in STAGES]
            chain = (
                ["twin_gt"]
                if asked == ["twin_gt"]
                else STAGES[: max(map(STAGES.index, asked), default=-1) + 1]
            )
            todo = [x for x in chain if x not in row["ran"]]
            msg = f"{todo[0]} failed (dvc repro rc={rc})" if todo else None
            if msg and msg not in row["fail"]:  # else a later call produced them: no longer failing
                row["fail"].append(msg)
    row["rc"] = max((rc for rc, _ in last.values()), default=None) if row["fail"] or not last else 0
    row["wall"] = sum(w for _, w in last.values()) if last else None
    sp = _json(d / "splat" / scene / "metrics.json")
    me = _json(d / "mesh" / scene / "metrics.json")
    tm = _json(d / "twin_metrics" / scene / "metrics.json")
    row["has"] = sp is not None or me is not None
    if not row["has"] and not calls:
        row["fail"].append("not run")
        return row
    if sp is None:
        row["fail"].append("no splat metrics.json")
    else:
        row.update(
            psnr=sp.get("psnr"),
            psnr_raw=sp.get("psnr_raw"),
            psnr_plan=sp.get("psnr_planning_views"),
            ssim=sp.get("ssim"),
            depth=sp.get("depth_error_mm_median"),
            n_gauss=sp.get("num_gaussians"),
            fit_s=sp.get("fit_time_s"),
            fit_cpu=sp.get("fit_cpu_s"),
            peak_mb=sp.get("peak_memory_mb"),
            exposure=sp.get("exposure_matched"),
        )
        if row["psnr"] is None or row["psnr"] < targets["psnr"]:
            row["miss"].append(f"PSNR {_num(row['psnr'], '.2f')} dB")
        if row["depth"] is None or row["depth"] > targets["depth"]:
            row["miss"].append(f"depth {_num(row['depth'], '.2f')} mm")
    if me is None:
        row["fail"].append("no mesh metrics.json")
    else:
        row.update(chamfer=me.get("chamfer_mm"), acc=me.get("accuracy_mm"), comp=me.get("completeness_mm"))
        if row["chamfer"] is None or row["chamfer"] > targets["chamfer"]:
            row["miss"].append(f"chamfer {_num(row['chamfer'], '.2f')} mm")
    if tm is not None:
        row.update(
            fscore=_worst(tm, "fscore_5mm"),
            iou=_worst(tm, "volume_iou"),
            centroid=_worst(tm, "centroid_error_mm"),
            twin_targets={k: v.get("met") for k, v in tm.get("targets", {}).items()},
        )
    return row


def _num(v, fmt: str) -> str:
    return "missing" if v is None else format(v, fmt)


def _cell(v, fmt) -> str:
    if v is None:
        return "–"
    return fmt.format(v) if fmt else str(v)


def table(rows: list[dict]) -> str:
    layouts = any("layout" in r for r in rows)
    head = (
        ["scene", "profile"]
        + (["click layout"] if layouts else [])
        + ["ran", "rc", "commit"]
        + [c[1] for c in COLUMNS]
        + ["misses (PSNR / depth / chamfer)"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["fail"] == ["not run"]:
            continue
        ran = "+".join(st.replace("twin_metrics", "tm").replace("twin_gt", "gt") for st in r["ran"]) or "–"
        cells = [r["scene"], r["profile"]] + ([r.get("layout", "?")] if layouts else [])
        cells += [ran, _cell(r["rc"], None), r.get("commit") or "?"]
        cells += [_cell(r.get(k), f) for k, _, f in COLUMNS]
        notes = r["fail"] + r["miss"]
        cells.append("ok" if not notes else "; ".join(r["fail"] + r["miss"]))
        if r["fail"]:
            cells[-1] = "**" + cells[-1] + "**"
        lines.append("| " + " | ".join(cells) + " |")
    for profile in sorted({r["profile"] for r in rows}):
        group = [r for r in rows if r["profile"] == profile and r["has"]]
        if not group:
            continue
        for name, fn in (("min", np.min), ("median", np.median), ("max", np.max)):
            cells = [f"*{name}*", profile] + ([""] if layouts else []) + [f"{len(group)} scenes", "", ""]
            for k, _, f in COLUMNS:
                vals = [r[k] for r in group if r.get(k) is not None]
                cells.append(_cell(float(fn(vals)) if vals else None, f))
            n_ok = sum(not (r["fail"] or r["miss"]) for r in group)
            cells.append(f"{n_ok}/{len(group)} meet all three" if name == "min" else "")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("workspaces", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="write the Markdown here")
    ap.add_argument("--note", default="", help="text put above the table (date, machine, load)")
    ap.add_argument("--times", nargs="*", type=Path, default=[], help="runner logs with END lines")
    ap.add_argument("--logs", type=Path, default=None, help="folder of per-call dvc repro logs")
    ap.add_argument(
        "--commit",
        nargs="*",
        default=[],
        metavar="SCENE=HASH",
        help="the commit a scene's splat/mesh ran at, where no runner log records it",
    )
    ap.add_argument("--layouts", action="store_true", help="compare cached layouts with the clicks' layouts")
    ap.add_argument("--psnr", type=float, default=TARGETS["psnr"], help="held-out PSNR target (dB, >=)")
    ap.add_argument(
        "--depth", type=float, default=TARGETS["depth"], help="median depth error target (mm, <=)"
    )
    ap.add_argument("--chamfer", type=float, default=TARGETS["chamfer"], help="mesh chamfer target (mm, <=)")
    args = ap.parse_args(argv)
    targets = {"psnr": args.psnr, "depth": args.depth, "chamfer": args.chamfer}
    times = read_times(args.times)
    commit_of = dict(c.split("=", 1) for c in args.commit)
    by_scene: dict[str, dict] = {}  # a scene's row from the first workspace that has its metrics
    for ws in args.workspaces:
        pipe = _yaml(ws / "pipeline.yaml")
        scenes = pipe.get("scenes") or sorted(p.name for p in (ws / "data" / "splat").glob("*"))
        for s in scenes:
            row = scene_row(ws, s, times, targets)
            row["profile"] = pipe.get("profile", "?")
            if s in commit_of:
                row["commit"] = commit_of[s]
            if args.layouts and row["fail"] != ["not run"]:
                row["layout"] = layout_change(ws, s)
            if s not in by_scene or (row["has"] and not by_scene[s]["has"]):
                by_scene[s] = row
    rows = list(by_scene.values())
    rows.sort(key=lambda r: (r["scene"].rsplit("_s", 1)[-1], r["scene"]))
    ran = [r for r in rows if r["has"]]
    fails = [r for r in rows if r["fail"] and r["fail"] != ["not run"]]
    not_run = [r["scene"] for r in rows if r["fail"] == ["not run"]]
    misses = [r for r in ran if r["miss"]]
    n_exp = sum(bool(r.get("exposure")) for r in ran)
    parts = [
        "# splat and mesh stages (and the twin's objects) on every synthetic scene",
        "",
        args.note.strip(),
        "",
        f"Targets (issue #5, for the default profile on the default synthetic scenes): held-out PSNR >= "
        f"{targets['psnr']:g} dB, median depth error <= {targets['depth']:g} mm, chamfer <= "
        f"{targets['chamfer']:g} mm. The `ci` profile is not held to them (it is sized to run splat + "
        "mesh in about two minutes), but its rows are checked the same way. `PSNR`: held-out frames "
        f"(a separate stretch of the orbit), exposure-matched where the stage matched it ({n_exp} of "
        f"{len(ran)} scenes), `PSNR raw`: without the gain; `PSNR plan views`: the four planning "
        "views rendered from ground truth. `worst F@5mm / IoU / centroid`: the twin's worst movable "
        "object (issue #6 targets: >= 0.8, >= 0.7, <= 5 mm). `ran`: stages whose outputs exist "
        "(tm = twin_metrics, gt = twin_gt); `rc`: the worst exit status of the runner's `dvc repro` "
        "calls for the scene; `repro s`: their summed wall time.",
        "",
        table(rows),
        "",
        f"Scenes with splat or mesh metrics: {len(ran)} of {len(rows)}; meeting all three targets: "
        f"{len(ran) - len(misses)} of {len(ran)}.",
    ]
    if not_run:
        parts += ["", f"Not run yet ({len(not_run)}): {', '.join(not_run)}."]
    if fails:
        parts += ["", "Failed:"]
        for r in fails:
            errs = stage_errors(args.logs, r["scene"])
            parts.append(f"- {r['scene']}: {'; '.join(r['fail'])}" + "".join(f"; `{e}`" for e in errs))
    if misses:
        counts = {
            k: sum(any(m.startswith(k) for m in r["miss"]) for r in misses)
            for k in ("PSNR", "depth", "chamfer")
        }
        parts += [
            "",
            "Misses per target: " + ", ".join(f"{k} {v}/{len(ran)}" for k, v in counts.items()) + ".",
        ]
    text = "\n".join(parts).replace("\n\n\n", "\n\n") + "\n"
    print(text)
    if args.out:
        from pwtf.io import write_text

        write_text(args.out, text, stage="bench")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
