"""Stage `score`: the plan executed in the ground-truth world, judged by the task's criterion,
beside the twin's and the critic's verdicts; metrics.json and a self-contained report.html.

    python stages/score.py <scene>      (normally via `dvc repro score@<scene>`)
"""

import sys

from _stage import run
from omegaconf import OmegaConf

from pwtf.io import StageError
from pwtf.scenes import load_scene
from pwtf.score.stage import main


def body(cfg, paths):
    manifest, _ = load_scene(paths.scan, "score")
    if not manifest.ground_truth:
        raise StageError("score", f"{manifest.name} is a capture: there is no ground-truth world to execute in",
                         paths.scan / "scene.json")
    score_cfg = OmegaConf.to_container(cfg.score, resolve=True)
    method = score_cfg.pop("method", "full")
    score_cfg.setdefault("data_root", str(paths.root))
    m = main(paths.scan / manifest.ground_truth / "world.json", paths.stage("episodes") / method,
             paths.stage("score") / method, score_cfg, scene=paths.scene)
    return (f"{method}: success {m['success']} in the ground-truth world, twin {m['twin_success']}, "
            f"final progress {m['final_progress']:.2f}")


if __name__ == "__main__":
    sys.exit(run("score", body, __doc__))
