"""Scripted top-down grasps in one or more twins: held after a 3 cm lift (and a carry) per trial.

    python bench/grasp_probe.py --object cucumber TWIN_JSON [TWIN_JSON ...] [--json out.json]

Per twin: 3 hand yaws (across the object's long axis, +-0.3 rad) x 4 grasp-point offsets; see
:mod:`pwtf.twin.grasp`. A diagnostic of the twin's collision geometry and physics (issue 6).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pwtf.io import write_json  # noqa: E402
from pwtf.twin.grasp import probe  # noqa: E402
from pwtf.twin.load import load  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("twins", nargs="+", help="twin.json files")
    ap.add_argument("--object", required=True)
    ap.add_argument("--no-carry", action="store_true")
    ap.add_argument("--json", help="write the per-trial results here")
    ap.add_argument("--grasp-z", type=float, help="grasp-point height, m (default: the object's mid-height)")
    a = ap.parse_args(argv)
    out = {}
    for path in a.twins:
        t0 = time.process_time()
        tw = load(path)
        try:
            trials = probe(tw, a.object, carry=not a.no_carry, grasp_z=a.grasp_z)
        finally:
            tw.close()
        held = sum(t.held_after_lift for t in trials)
        carried = sum(bool(t.held_after_carry) for t in trials)
        out[path] = dict(
            trials=len(trials),
            held_after_lift=held,
            held_after_carry=None if a.no_carry else carried,
            rise_mm=[t.rise_mm for t in trials],
            carry_rise_mm=[t.carry_rise_mm for t in trials],
            cpu_s=round(time.process_time() - t0, 1),
            per_trial=[t.to_dict() for t in trials],
        )
        print(
            f"{path}: held after lift {held}/{len(trials)}"
            + ("" if a.no_carry else f", after carry {carried}/{len(trials)}")
            + "; "
            f"rise mm {out[path]['rise_mm']}",
            flush=True,
        )
    if a.json:
        write_json(a.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
