"""Hydra sweeps over cached twins: one folder per job with its resolved config and results, and a
summary table over the jobs of a sweep (``python -m pwtf.sweeps <sweep_dir>`` rebuilds it)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pwtf.io import write_json, write_text

RESULT = "result.json"


def summarize(sweep_dir: str | Path) -> Path:
    """Collect every job's result.json under ``sweep_dir`` into summary.json and summary.md."""
    sweep_dir = Path(sweep_dir)
    rows = []
    for res in sorted(sweep_dir.glob(f"*/{RESULT}")):
        row = json.loads(res.read_text())
        row["job"] = res.parent.name
        rows.append(row)
    write_json(sweep_dir / "summary.json", rows, "plan")
    keys = sorted({k for r in rows for k in r.get("overrides", {})})
    head = ["job", *keys, "success_in_twin", "steps", "wall_time_s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            r["job"],
            *(str(r.get("overrides", {}).get(k, "")) for k in keys),
            str(r.get("success_in_twin")),
            str(r.get("steps")),
            f"{r.get('wall_time_s', 0):.1f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return write_text(sweep_dir / "summary.md", "\n".join(lines) + "\n", "plan")


if __name__ == "__main__":
    print(summarize(sys.argv[1]).read_text())
