"""Stage `segment`: the task's objects cut out of the scene mesh and named.

    python stages/segment.py <scene>      (normally via `dvc repro segment@<scene>`)

Reads the scene mesh (mesh stage), the keyframe cameras (poses), scene.json (the instruction) and
the config: the objects' names (segment.movable / segment.targets; conf/objects/<scene>.yaml for
the synthetic scenes) and, for each name, a click (segment.points / segment.pixels) that decides
when the naming critic (segment.critic) declines to pick a candidate crop. Never reads ground truth.
"""

import sys

from _stage import run

from pwtf.config import as_dataclass
from pwtf.scenes import load_scene
from pwtf.segment.config import SegmentConfig
from pwtf.segment.naming import naming_critic
from pwtf.segment.stage import main


def body(cfg, paths):
    manifest, _ = load_scene(paths.scan, "segment")
    seg_cfg = as_dataclass(SegmentConfig, cfg.segment)
    out = main(
        paths.stage("mesh") / "scene.ply",
        paths.stage("poses") / "cameras.json",
        manifest.instruction,
        naming_critic(seg_cfg.critic),
        paths.stage("segment"),
        seg_cfg,
    )
    from pwtf.io import read_json

    objs = read_json(out, "segment")["objects"]
    named = ", ".join(f"{o['name']} ({o['role']}, by {describe(o['naming'])})" for o in objs)
    return f"{len(objs)} objects: {named or 'none'} -> {out.parent}"


def describe(how: dict) -> str:
    """One phrase saying how a name was resolved."""
    if how.get("how") == "critic":
        return f"critic {how.get('critic', '')} pick"
    if how.get("how") == "point":
        text = f"configured click, {100 * how.get('distance_m', 0.0):.1f} cm off"
        if how.get("grown"):
            text += f", grown from it ({how['grown'].get('faces', 0)} faces)"
        if how.get("enclosed"):
            text += f", inside its footprint (floor added: {how['enclosed'].get('floor_faces', 0)} faces)"
        return text + (" — critic declined" if how.get("critic_declined") else "")
    return str(how.get("how", "?"))


if __name__ == "__main__":
    sys.exit(run("segment", body, __doc__))
