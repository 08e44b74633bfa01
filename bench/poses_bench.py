"""Benchmark of the poses stage: time and peak memory per phase on a rendered 60-keyframe scan.

    OMP_NUM_THREADS=1 python bench/poses_bench.py [--views 60] [--width 640] [--height 480]
        [--preset video|phone|fast] [--features 8192] [--first-octave -1] [--keep DIR]

Phases: render (not part of the stage), keyframes, detect_board, extract, match, map, undistort,
align (PnP + RANSAC Sim(3) + board checks). Peak memory is the process's resident set size
sampled every 20 ms during each phase (pycolmap runs in-process), and the overall
``resource.getrusage`` maximum.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pwtf.capture.keyframes import KeyframeConfig, extract_keyframes  # noqa: E402
from pwtf.geometry import rotation_angle_deg  # noqa: E402
from pwtf.poses import align, sfm, testscene  # noqa: E402
from pwtf.poses.export import c2w_of, pinhole_K, undistort, undistort_points  # noqa: E402


class Sampler:
    """Resident set size of this process, sampled in a thread."""

    def __init__(self, period=0.02):
        self.period, self.peak, self._stop = period, 0, threading.Event()
        self._page = os.sysconf("SC_PAGE_SIZE")
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _rss(self):
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * self._page

    def _run(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self._rss())
            time.sleep(self.period)

    def reset(self):
        self.peak = self._rss()

    def stop(self):
        self._stop.set()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--views", type=int, default=60)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--square", type=float, default=0.04, help="board square (m)")
    ap.add_argument("--preset", default="video", choices=sorted(sfm.SFM_PRESETS))
    ap.add_argument("--features", type=int, default=None, help="override max SIFT features")
    ap.add_argument("--first-octave", type=int, default=None)
    ap.add_argument("--keep", default=None, help="keep the work folder here")
    args = ap.parse_args()

    cfg = sfm.SFM_PRESETS[args.preset]
    if args.features is not None:
        cfg = dataclasses.replace(cfg, max_num_features=args.features)
    if args.first_octave is not None:
        cfg = dataclasses.replace(cfg, first_octave=args.first_octave)
    spec = testscene.DEFAULT_BOARD.__class__(7, 6, args.square)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="poses-bench-"))
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    rows: list[tuple[str, float, float]] = []
    sampler = Sampler()

    def phase(name, fn):
        sampler.reset()
        t = time.perf_counter()
        out = fn()
        rows.append((name, time.perf_counter() - t, sampler.peak / 2**20))
        print(f"  {name:<13s} {rows[-1][1]:7.2f} s   peak RSS {rows[-1][2]:7.0f} MiB", flush=True)
        return out

    print(
        f"poses bench: {args.views} views {args.width}x{args.height}, preset {args.preset} "
        f"({cfg.max_num_features} features, first octave {cfg.first_octave}), "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, {os.cpu_count()} cores"
    )
    src, gt = phase(
        "render", lambda: testscene.render(work / "scene", args.views, args.width, args.height, spec)
    )
    raw = work / "keyframes"
    kfs = phase("keyframes", lambda: extract_keyframes(src, raw, KeyframeConfig(num=args.views)))
    names = [k.file for k in kfs]
    corners = phase("detect_board", lambda: align.detect_boards({n: raw / n for n in names}, spec))
    db = work / "database.db"
    phase("extract", lambda: sfm.extract(db, raw, names, cfg))
    phase("match", lambda: sfm.match(db, cfg))
    rec = phase("map", lambda: sfm.reconstruct(db, raw, work / "models", cfg))
    und, und_dir = phase("undistort", lambda: undistort(rec, raw, work))

    def do_align():
        K = pinhole_K(next(iter(und.cameras.values())))
        cam = next(iter(rec.cameras.values()))
        c2w = {i.name: c2w_of(i) for i in und.images.values() if i.has_pose}
        und_c = {n: undistort_points(c, cam, K) for n, c in corners.items() if n in c2w}
        poses = align.board_poses(und_c, K, spec)
        sim, m = align.align_to_board(c2w, poses, align.AlignConfig())
        m.update(align.board_checks(poses, {n: sim.c2w(x) for n, x in c2w.items()}, K, spec))
        return sim, c2w, m

    sim, c2w, am = phase("align", do_align)
    sampler.stop()

    truth = {f"frame_{f.source_index:06d}.png": np.asarray(f.c2w) for f in gt.frames}
    ce = [1000 * np.linalg.norm(sim.c2w(m)[:3, 3] - truth[n][:3, 3]) for n, m in c2w.items()]
    re = [rotation_angle_deg(sim.c2w(m)[:3, :3], truth[n][:3, :3]) for n, m in c2w.items()]
    stage = [r for r in rows if r[0] != "render"]
    print(f"\n  {'phase':<13s} {'time s':>8s} {'peak MiB':>9s}")
    for name, t, mem in rows:
        print(f"  {name:<13s} {t:8.2f} {mem:9.0f}")
    print(f"  {'stage total':<13s} {sum(r[1] for r in stage):8.2f} {max(r[2] for r in stage):9.0f}")
    print(f"  getrusage max RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    print(
        f"\n  registered {rec.num_reg_images()}/{len(names)}, {rec.num_points3D()} points, "
        f"reprojection {rec.compute_mean_reprojection_error():.2f} px; board in {len(corners)} frames"
    )
    print(
        f"  alignment residual {am['alignment_residual_mm']:.2f} mm, scale error {am['scale_error_pct']:+.3f} %; "
        f"vs truth: centre median {np.median(ce):.2f} mm, max {np.max(ce):.2f} mm, "
        f"rotation median {np.median(re):.3f} deg"
    )
    try:
        load = os.getloadavg()
        print(f"  load average during the run: {load[0]:.1f} (1 min), {load[1]:.1f} (5 min)")
    except OSError:
        pass
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
