"""Stage `plan`: model-predictive control with CEM in a twin, futures judged by a critic.

Two ways to run it, over the same conf/ tree and schema:

    python stages/plan.py <scene>
        the DVC stage (`dvc repro plan@<scene>`): reads data/config/<scene>/plan.yaml and writes
        data/episodes/<scene>/<method>/

    python stages/plan.py --multirun scene=<scene> plan.mpc.cem.samples=30,90 plan.mpc.cem.iterations=1,3
        a Hydra sweep against the cached twin (never rebuilt): each job writes its episode and
        resolved config under sweeps/<time>/<job>/ (outside DVC's outputs), plus
        sweeps/<time>/summary.md. Add `hydra/launcher=joblib` (pip install hydra-joblib-launcher)
        to run jobs on several cores; a cluster launcher (e.g. submitit) plugs in the same way.

The paper's ablations are flags of plan.mpc (recorded in episode.json under ``config``):
``plan.mpc.fixed_view=top`` (w/o views), ``plan.mpc.use_subtasks=false`` (w/o subtasks),
``plan.mpc.cem.refit=false`` (w/o CEM). ``plan.mpc.renderer=layered`` draws futures from the
twin's Gaussians with the gripper by pybullet (pwtf.sim.layered; default ``tiny``: TinyRenderer).
"""

import sys
import time
from pathlib import Path

from _stage import run

from pwtf.config import as_dataclass, project_root
from pwtf.io import StageError
from pwtf.paths import ScenePaths


def _twin_json(paths: ScenePaths, which: str) -> Path:
    folder = {"ground_truth": "twin_gt", "reconstruction": "twin"}.get(which)
    if folder is None:
        raise StageError("plan", f"plan.twin must be 'ground_truth' or 'reconstruction', got {which!r}")
    twin = paths.stage(folder) / "twin.json"
    if not twin.is_file():
        raise StageError(
            "plan",
            "the twin to plan in is missing",
            twin,
            f"run `dvc repro {folder}@{paths.scene}` or `dvc pull {folder}@{paths.scene}`",
        )
    return twin


def run_plan(plan_cfg, paths: ScenePaths, out_dir: Path):
    from pwtf.plan.mpc import MpcConfig, plan
    from pwtf.scenes import load_scene

    manifest, _ = load_scene(paths.scan, "plan")
    if not manifest.ground_truth:
        raise StageError(
            "plan",
            "planning a capture needs a task goal; only synthetic scenes have one so far",
            paths.scan / "scene.json",
        )
    # The oracle reads only the task's goal specification from world.json, never object states.
    world_json = paths.scan / manifest.ground_truth / "world.json"
    mpc = as_dataclass(MpcConfig, plan_cfg.mpc)
    from omegaconf import OmegaConf

    critic = OmegaConf.to_container(plan_cfg.critic, resolve=True)
    return plan(
        _twin_json(paths, plan_cfg.twin), world_json, out_dir, critic, mpc, scene=paths.scene, progress=True
    )


def body(cfg, paths):
    out = paths.stage("episodes") / cfg.plan.method
    episode = run_plan(cfg.plan, paths, out)
    return (
        f"{cfg.plan.method}: {len(episode.steps)} steps, success in twin {episode.success_in_twin}, "
        f"critic {episode.critic} -> {out}"
    )


def sweep_main():
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from pwtf.config import _register, schema_node
    from pwtf.io import write_json
    from pwtf.sweeps import RESULT, summarize

    _register()

    @hydra.main(config_path=str(project_root() / "conf"), config_name="config", version_base="1.3")
    def job(cfg):
        cfg = OmegaConf.merge(schema_node(), OmegaConf.to_container(cfg))  # same schema check as compose
        hc = HydraConfig.get()
        out = Path(hc.runtime.output_dir)
        paths = ScenePaths(cfg.scene.name, project_root() / "data")
        t0 = time.perf_counter()
        try:
            episode = run_plan(cfg.plan, paths, out / "episode")
        except StageError as exc:
            print(exc, file=sys.stderr)
            raise SystemExit(2) from exc
        (out / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
        overrides = dict(o.split("=", 1) for o in hc.overrides.task if "=" in o)
        write_json(
            out / RESULT,
            {
                "overrides": overrides,
                "success_in_twin": episode.success_in_twin,
                "steps": len(episode.steps),
                "wall_time_s": time.perf_counter() - t0,
                "critic": episode.critic,
            },
            "plan",
        )
        if hc.mode.name == "MULTIRUN":
            print(summarize(out.parent).read_text())

    job()


if __name__ == "__main__":
    hydra_mode = any("=" in a or a in ("-m", "--multirun", "--cfg", "--help", "-h") for a in sys.argv[1:])
    if hydra_mode:
        sweep_main()
    else:
        sys.exit(run("plan", body, __doc__))
