"""Self-contained HTML reports: one page per scene (trial) and an index with the success table.

Everything is embedded (images and the video as base64 data URIs; no scripts, no external
resources), so a report is one file that opens anywhere. Embedded media are capped at
:attr:`ReportConfig.max_bytes`; what does not fit is replaced by a note.

The verdict is machine-checkable: the page has one element ``id="verdict"`` with
``data-success``, ``data-twin-success`` and ``data-critic-verdict`` ('true', 'false' or 'none'),
equal to metrics.json.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pwtf.score import media

STAGES_SHOWN = ("scan", "poses", "splat", "mesh", "segment", "twin", "twin_gt", "plan")
"""Stages whose metrics.json the report shows (data/scenes/<S>/ for scan, the episode folder or
data/plan/<S>/ for plan, data/<stage>/<S>/ for the others)."""


@dataclass
class ReportConfig:
    """What a report embeds."""

    max_bytes: int = 20_000_000
    """Budget for embedded media (base64), bytes; later media are left out with a note."""
    video_fps: float = 30.0
    """Frame rate of the execution video."""
    max_metric_rows: int = 60
    """Rows per stage-metrics table (nested metrics are flattened)."""


def _b(v) -> str:
    return "none" if v is None else ("true" if v else "false")


def _e(s) -> str:
    return html.escape(str(s), quote=True)


class _Budget:
    def __init__(self, limit: int):
        self.limit, self.used, self.skipped = limit, 0, 0

    def take(self, uri: str) -> bool:
        if self.used + len(uri) > self.limit:
            self.skipped += 1
            return False
        self.used += len(uri)
        return True


CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;max-width:1200px;color:#222}
h1{font-size:1.5em} h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0} td,th{border:1px solid #ccc;padding:.25em .5em;font-size:.9em;
vertical-align:top} th{background:#f4f4f4;text-align:left}
.ok{color:#0a7a24;font-weight:bold} .fail{color:#b00020;font-weight:bold} .note{color:#777;font-style:italic}
figure{display:inline-block;margin:.3em;text-align:center} figcaption{font-size:.8em;color:#555}
img,video{image-rendering:pixelated;border:1px solid #ddd}
pre{background:#f7f7f7;padding:.5em;overflow:auto;max-height:30em;font-size:.8em}
#verdict{padding:.6em 1em;border-radius:6px;display:inline-block;margin:.5em 0}
#verdict[data-success=true]{background:#e3f6e8} #verdict[data-success=false]{background:#fde7ea}
"""


def _page(title: str, body: str) -> str:
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<title>{_e(title)}</title><link rel="icon" href="data:,"><style>{CSS}</style></head>\n'
        f"<body>\n{body}\n</body></html>\n"
    )


def _img(
    budget: _Budget,
    image: np.ndarray | None = None,
    path: Path | None = None,
    caption: str = "",
    width: int | None = None,
) -> str:
    if image is None and (path is None or not Path(path).is_file()):
        return f'<p class="note">{_e(caption or "image")}: not available</p>'
    uri = media.image_uri(image) if image is not None else media.file_uri(path)
    if not budget.take(uri):
        return f'<p class="note">{_e(caption)}: left out (report size limit)</p>'
    w = f' width="{int(width)}"' if width else ""
    return f'<figure><img src="{uri}" alt="{_e(caption)}"{w}><figcaption>{_e(caption)}</figcaption></figure>'


def _flatten(d: Any, prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            out += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(d, list) and d and all(isinstance(x, dict) for x in d):
        out.append((prefix, f"[{len(d)} entries]"))
    else:
        out.append((prefix, d))
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        s = ", ".join(_fmt(x) for x in v[:8])
        return f"[{s}{', …' if len(v) > 8 else ''}]"
    return str(v)


def _kv_table(d: dict, max_rows: int) -> str:
    rows = _flatten(d)
    extra = len(rows) - max_rows
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(_fmt(v))}</td></tr>" for k, v in rows[:max_rows])
    if extra > 0:
        body += f'<tr><td colspan=2 class="note">{extra} more entries in metrics.json</td></tr>'
    return f"<table>{body}</table>"


def _stage_metrics(
    data_root: Path | None, scene: str, cfg: ReportConfig, episode_dir: Path | None = None
) -> str:
    parts = []
    for stage in STAGES_SHOWN:
        path = None
        if stage == "plan" and episode_dir is not None and (episode_dir / "metrics.json").is_file():
            path = episode_dir / "metrics.json"
        elif data_root is not None:
            folder = data_root / "scenes" / scene if stage == "scan" else data_root / stage / scene
            path = folder / "metrics.json"
        if path is None or not path.is_file():
            parts.append(
                f'<h3>{stage}</h3><p class="note">no {stage} metrics.json for this scene '
                f"({_e(path) if path else 'no data folder'}); stage not run or not applicable</p>"
            )
            continue
        try:
            m = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            parts.append(f'<h3>{stage}</h3><p class="note">unreadable metrics.json: {_e(exc)}</p>')
            continue
        parts.append(
            f"<h3>{stage}</h3>"
            + (
                _kv_table(m, cfg.max_metric_rows)
                if isinstance(m, dict)
                else f"<pre>{_e(json.dumps(m)[:2000])}</pre>"
            )
        )
    return "".join(parts)


def _find_image(folder: Path | None, words=("render", "preview", "test", "view")) -> Path | None:
    if folder is None or not folder.is_dir():
        return None
    pngs = sorted(list(folder.glob("*.png")) + list(folder.glob("*/*.png")))
    for w in words:
        for q in pngs:
            if w in q.name.lower():
                return q
    return pngs[0] if pngs else None


def _step_images(episode_dir: Path | None, k: int) -> list[Path]:
    """Prompt images the planner may have left for step k (e.g. images/step_003_grid.png)."""
    if episode_dir is None or not episode_dir.is_dir():
        return []
    return sorted(q for q in episode_dir.rglob(f"*{k:03d}*.png") if "states" not in q.parts)[:4]


def verdict_html(metrics: dict) -> str:
    s, t, c = metrics.get("success"), metrics.get("twin_success"), metrics.get("critic_verdict")
    label = "SUCCESS" if s else "FAILURE"
    reason = metrics.get("reason") or ""
    return (
        f'<div id="verdict" data-success="{_b(s)}" data-twin-success="{_b(t)}" '
        f'data-critic-verdict="{_b(c)}"><span class="{"ok" if s else "fail"}">{label}</span> in the '
        f"ground-truth world{(': ' + _e(reason)) if reason else ''}</div>"
    )


def scene_report(
    result,
    metrics: dict,
    *,
    scene: str = "",
    data_root=None,
    episode_dir=None,
    cfg: ReportConfig | None = None,
    video: tuple[bytes, str] | None = None,
) -> str:
    """The HTML page of one scored trial (``result`` a :class:`pwtf.score.execute.ScoreResult`)."""
    cfg = cfg or ReportConfig()
    budget = _Budget(cfg.max_bytes)
    scene = scene or metrics.get("scene", "")
    data_root = Path(data_root) if data_root else None
    episode_dir = Path(episode_dir) if episode_dir else None
    m = metrics
    out = [
        f"<h1>pwtf — {_e(scene)}</h1>",
        f"<p><b>Task</b> {_e(m.get('task'))} — <b>instruction</b> “{_e(m.get('instruction'))}” — "
        f"<b>method</b> {_e(m.get('method'))}, <b>critic</b> {_e(m.get('critic'))}</p>",
        verdict_html(m),
    ]
    # Verdicts in both worlds.
    fid = m.get("fidelity", {})
    rows = [
        ("ground-truth world (criterion)", _b(m.get("success")), m.get("reason") or ""),
        ("twin (criterion, " + _e(m.get("twin_source", "")) + ")", _b(m.get("twin_success")), ""),
        ("twin during planning (episode.json)", _b(m.get("episode_success_in_twin")), ""),
        ("critic's verdict", _b(m.get("critic_verdict")), m.get("critic", "")),
    ]
    out.append(
        "<h2>Verdicts</h2><table><tr><th>judge</th><th>success</th><th>note</th></tr>"
        + "".join(
            f'<tr><td>{a}</td><td class="{"ok" if b == "true" else "fail"}">{b}</td><td>{_e(c)}</td></tr>'
            for a, b, c in rows
        )
        + "</table>"
    )
    psnr_mean, iou_mean = fid.get("psnr_mean"), fid.get("iou_mean")
    out.append(
        f"<p>Final progress {m.get('final_progress', 0):.3f} (twin {_fmt(m.get('twin_final_progress'))}); "
        f"criterion first held after step {_e(m.get('success_step'))}; "
        f"future fidelity: PSNR {_fmt(psnr_mean)} dB, mask IoU {_fmt(iou_mean)}; "
        f"{m.get('rows_executed', 0)}/{m.get('rows_total', 0)} trajectory rows executed.</p>"
    )
    # Scan.
    out.append("<h2>Scan</h2>")
    sheet = data_root / "scenes" / scene / "contact_sheet.png" if data_root else None
    if sheet is not None and sheet.is_file():
        out.append(_img(budget, path=sheet, caption="scan contact sheet"))
    else:
        out.append('<p class="note">no scan contact sheet (data/scenes/&lt;scene&gt;/contact_sheet.png)</p>')
    out.append("<h2>Stage metrics</h2>" + _stage_metrics(data_root, scene, cfg, episode_dir))
    # Twin beside the splat render.
    out.append("<h2>Twin and reconstruction</h2>")
    prev = getattr(result, "previews", {}) or {}
    out.append(_img(budget, prev.get("twin"), caption=f"twin, start ({getattr(result, 'video_view', '')})"))
    out.append(_img(budget, prev.get("world"), caption="ground truth, start"))
    splat = _find_image(data_root / "splat" / scene if data_root else None)
    if splat is not None:
        out.append(_img(budget, path=splat, caption=f"splat render ({splat.name})"))
    else:
        out.append('<p class="note">no splat render for this scene</p>')
    # Planning steps.
    out.append("<h2>Planning steps</h2>")
    images = {d["step"]: d for d in getattr(result, "images", [])}
    per_step = fid.get("per_step", [])
    if not per_step:
        out.append('<p class="note">no step was executed</p>')
    else:
        head = (
            "<tr><th>step</th><th>subtask / view</th><th>twin after the step (prediction)</th>"
            "<th>ground truth after the step</th><th>criterion (world / twin)</th><th>progress (world / twin)"
            "</th><th>PSNR, IoU</th></tr>"
        )
        body = []
        for s in per_step:
            k = s["step"]
            im = images.get(k, {})
            prompt = "".join(
                _img(budget, path=q, caption=q.name, width=192) for q in _step_images(episode_dir, k)
            )
            iou = ", ".join(f"{_e(n)} {_fmt(v)}" for n, v in (s.get("iou") or {}).items())
            body.append(
                f"<tr><td>{k}</td><td>{_e(s.get('subtask'))}<br><i>view: {_e(s.get('view'))}</i>{prompt}</td>"
                f"<td>{_img(budget, im.get('twin'), caption='twin', width=192)}</td>"
                f"<td>{_img(budget, im.get('world'), caption='world', width=192)}</td>"
                f"<td>{_b(s.get('success'))} / {_b(s.get('twin_success'))}</td>"
                f"<td>{_fmt(s.get('progress'))} / {_fmt(s.get('twin_progress'))}</td>"
                f"<td>{_fmt(s.get('psnr'))} dB<br>{iou}</td></tr>"
            )
        out.append(f"<table>{head}{''.join(body)}</table>")
    # The executed trajectory.
    out.append("<h2>Execution in the ground-truth world</h2>")
    frames = getattr(result, "frames", [])
    if video is None and frames:
        video = media.video(frames, cfg.video_fps)
    if video is None:
        out.append('<p class="note">no video (nothing was executed)</p>')
    else:
        data, mime = video
        uri = media.data_uri(data, mime)
        if not budget.take(uri):
            out.append('<p class="note">video left out (report size limit)</p>')
        elif mime.startswith("video/"):
            h, w = frames[0].shape[:2] if frames else (160, 160)
            out.append(
                f'<video id="execution" controls loop muted autoplay playsinline width="{2 * w}" '
                f'height="{2 * h}"><source src="{uri}" type="{mime}">'
                f"your browser cannot play H.264 video</video>"
            )
        else:
            out.append(
                f'<figure><img id="execution" src="{uri}" alt="execution">'
                f"<figcaption>execution (animated)</figcaption></figure>"
            )
    if m.get("grasps"):
        out.append("<p>Grasps (stopped at the force threshold): " + _e(json.dumps(m["grasps"])) + "</p>")
    if budget.skipped:
        out.append(
            f'<p class="note">{budget.skipped} media left out to keep the report under '
            f"{cfg.max_bytes / 1e6:.0f} MB</p>"
        )
    out.append(
        "<h2>metrics.json</h2><details><summary>show</summary><pre>"
        + _e(json.dumps(m, indent=1))
        + "</pre></details>"
    )
    return _page(f"pwtf score — {scene}", "\n".join(out))


def index_html(
    rows: list,
    reports: dict[str, str] | None = None,
    plot_png: Path | None = None,
    trials: list | None = None,
) -> str:
    """Index page: the success table (rows of :func:`pwtf.score.suite.success_table`), the bar plot,
    and links to the per-scene reports (scene -> relative href)."""
    methods = sorted({r.method for r in rows})
    tasks = list(dict.fromkeys(r.task for r in rows))
    cell = {(r.task, r.method): r for r in rows}
    head = "<tr><th>task</th>" + "".join(f"<th>{_e(m)}</th>" for m in methods) + "</tr>"
    body = []
    for t in tasks:
        tds = []
        for m in methods:
            r = cell.get((t, m))
            if r is not None and r.trials == 0:
                from pwtf.score.suite import _cell

                tds.append(f'<td class="note" data-task="{_e(t)}" data-method="{_e(m)}">{_e(_cell(r))}</td>')
                continue
            tds.append(
                "<td>–</td>"
                if r is None
                else f'<td data-task="{_e(t)}" data-method="{_e(m)}" data-successes="{r.successes}" '
                f'data-trials="{r.trials}">{r.successes}/{r.trials} ({100 * r.rate:.0f}%, '
                f"95% CI {100 * r.ci_low:.0f}–{100 * r.ci_high:.0f}%)</td>"
            )
        body.append(f"<tr><th>{_e(t)}</th>{''.join(tds)}</tr>")
    out = [
        "<h1>pwtf — results</h1>",
        f'<table id="success-table">{head}{"".join(body)}</table>',
        "<p>Successes/trials in the ground-truth world with 95% Wilson intervals; failed and missing "
        "trials count as failures.</p>",
    ]
    if plot_png is not None and Path(plot_png).is_file():
        out.append(f'<img src="{media.file_uri(Path(plot_png))}" alt="success by task">')
    if trials:
        out.append(
            "<h2>Trials</h2><table><tr><th>scene</th><th>method</th><th>success</th><th>reason</th></tr>"
        )
        for t in trials:
            link = getattr(t, "report", "") or (reports or {}).get(t.scene)
            name = f'<a href="{_e(link)}">{_e(t.scene)}</a>' if link else _e(t.scene)
            status = getattr(t, "status", "scored")
            if status in ("not_run", "not_applicable"):
                verdict = f'<td class="note">{_e(status.replace("_", " "))}</td>'
            else:
                verdict = f'<td class="{"ok" if t.success else "fail"}">{_b(t.success)}</td>'
            seed = getattr(t, "seed", None)
            out.append(
                f"<tr><td>{name}</td><td>{_e(t.method)}{'' if seed is None else f' (seed {seed})'}</td>"
                f"{verdict}<td>{_e(t.reason)}</td></tr>"
            )
        out.append("</table>")
    elif reports:
        out.append(
            "<ul>" + "".join(f'<li><a href="{_e(h)}">{_e(s)}</a></li>' for s, h in reports.items()) + "</ul>"
        )
    return _page("pwtf results", "\n".join(out))


def write_index(trials: list, out_html, reports: dict[str, str] | None = None, plot_png=None) -> Path:
    """Write the index page for ``trials`` (:class:`pwtf.score.suite.Trial`)."""
    from pwtf.io import write_text
    from pwtf.score.suite import success_table

    return write_text(out_html, index_html(success_table(trials), reports, plot_png, trials), "score")
