"""One real DVC run of the reconstruction chain (ci profile, one scene) in a temporary git+DVC
repository, shared by the twin pipeline tests of one pytest process (test_capture_twin.py,
test_dvc_remote.py): scan -> poses -> splat -> mesh -> segment -> twin (+ twin_metrics, twin_gt)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
SCENE = "cucumber_basket_s0"
# Smaller than ci (36 frames, 30 keyframes) to keep the module quick; the chain is what is tested.
OVERRIDES = [
    "scan.frames=24",
    "poses.keyframes.num=20",
    "plan.mpc.max_steps=1",
    "plan.mpc.cem.samples=8",
    "plan.mpc.cem.iterations=1",
]
_RUN: dict = {}


def env_for(cwd) -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    env.pop("PWTF_ROOT", None)
    env["PYTHONPATH"] = str(cwd)  # import pwtf from the copied project: the code DVC hashes runs
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def sh(cwd, *args, check=True, timeout=1800) -> str:
    out = subprocess.run(
        list(args), cwd=cwd, env=env_for(cwd), capture_output=True, text=True, timeout=timeout
    )
    if check:
        assert out.returncode == 0, (
            f"{' '.join(map(str, args))} failed:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}"
        )
    return out.stdout + out.stderr


def dvc(cwd, *args, check=True) -> str:
    return sh(cwd, sys.executable, "-m", "dvc", *args, check=check)


def ran(output: str) -> list[str]:
    return sorted(set(re.findall(r"Running stage '([^']+)'", output)))


def make_project(root: Path, overrides=OVERRIDES) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    # .dvcignore as in the repository: numba and Python caches written beside the code are not code.
    for item in ("dvc.yaml", ".dvcignore", "conf", "stages", "pwtf", "data/captures"):
        src = REPO / item
        if src.is_dir():
            shutil.copytree(src, root / item, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(src, root / item)
    pipeline = {"profile": "ci", "scenes": [SCENE], "overrides": list(overrides), "twin": "twin"}
    (root / "pipeline.yaml").write_text(yaml.safe_dump(pipeline))
    sh(root, "git", "init", "-q")
    sh(root, "git", "config", "user.email", "test@pwtf")
    sh(root, "git", "config", "user.name", "pwtf test")
    dvc(root, "init", "-q")
    dvc(root, "config", "core.analytics", "false")
    return root


def twin_project(tmp_path_factory) -> tuple[Path, str]:
    """(project root, dvc output) after `dvc repro twin_metrics@S twin_gt@S` (built once per process)."""
    if "root" not in _RUN:
        root = make_project(tmp_path_factory.mktemp("twinproj"))
        out = dvc(root, "repro", f"twin_metrics@{SCENE}", f"twin_gt@{SCENE}")
        _RUN.update(root=root, out=out)
    return _RUN["root"], _RUN["out"]


# ----------------------------------------------------------------------------- the fast variant

FAST_OVERRIDES = [
    "segment.views=24",
    "plan.mpc.max_steps=1",
    "plan.mpc.cem.samples=8",
    "plan.mpc.cem.iterations=1",
]
UPSTREAM = ("scan", "poses", "splat", "mesh")


def handmade_project(tmp_path_factory) -> tuple[Path, str]:
    """A project whose scan/poses/splat/mesh outputs are made by hand (a true-depth TSDF mesh and
    true-surface Gaussians of cucumber_basket seed 0, tests/segment/seg_scene.py) and recorded with
    `dvc commit`; then `dvc repro twin_metrics@S twin_gt@S` runs the real segment and twin stages.
    Returns (root, the repro's output). Built once per process."""
    if "fast_root" in _RUN:
        return _RUN["fast_root"], _RUN["fast_out"]
    sys.path.insert(0, str(REPO / "tests" / "segment"))
    import seg_scene

    from pwtf import schemas
    from pwtf.splat.ply import write_ply

    scene = seg_scene.cached_scene(tmp_path_factory)
    root = make_project(tmp_path_factory.mktemp("handmade"), FAST_OVERRIDES)
    dvc(root, "repro", "-s", f"config@{SCENE}")
    data = root / "data"
    scan = data / "scenes" / SCENE
    shutil.copytree(scene["world_json"].parent, scan / "gt")
    world = schemas.load(scan / "gt" / "world.json", schemas.World)
    (scan / "scan.mp4").write_bytes(b"not a video: made by hand for the test")
    schemas.save(
        scan / "scene.json",
        schemas.SceneManifest(
            name=SCENE,
            kind="synthetic",
            instruction=world.instruction,
            board=world.board,
            robot=world.robot,
            video="scan.mp4",
            task=world.task,
            ground_truth="gt",
        ),
    )
    (data / "poses" / SCENE).mkdir(parents=True)
    shutil.copy2(scene["cameras"], data / "poses" / SCENE / "cameras.json")
    (data / "splat" / SCENE).mkdir(parents=True)
    gauss, _ = seg_scene.surface_gaussians(scene["world_json"], ["cucumber", "basket"])
    write_ply(data / "splat" / SCENE / "gaussians.ply", gauss)
    (data / "mesh" / SCENE).mkdir(parents=True)
    shutil.copy2(scene["mesh"], data / "mesh" / SCENE / "scene.ply")
    dvc(root, "commit", "-f", *[f"{s}@{SCENE}" for s in UPSTREAM])
    out = dvc(root, "repro", f"twin_metrics@{SCENE}", f"twin_gt@{SCENE}")
    _RUN.update(fast_root=root, fast_out=out)
    return root, out


def as_capture(root: Path) -> None:
    """Declare the project's scene a user capture: ground truth removed, scene.json without it."""
    from pwtf import schemas

    scan = root / "data" / "scenes" / SCENE
    m = schemas.load(scan / "scene.json", schemas.SceneManifest)
    m.kind, m.ground_truth, m.task = "capture", "", ""
    shutil.rmtree(scan / "gt")
    schemas.save(scan / "scene.json", m)


def twin_files(twin_dir: Path) -> dict[str, bytes]:
    """Every file of a twin folder but its metrics.json (timings), by relative path."""
    return {
        str(p.relative_to(twin_dir)): p.read_bytes()
        for p in sorted(twin_dir.rglob("*"))
        if p.is_file() and p.name != "metrics.json"
    }
