"""Segmentation accuracy against a synthetic world's ground truth (metrics only: nothing that
builds a segmentation or a twin may call these)."""

from __future__ import annotations

from pathlib import Path

import trimesh

from pwtf import schemas


def true_surface(world_json, name: str) -> trimesh.Trimesh | None:
    """GROUND TRUTH: an object's watertight surface in the table frame (None if unknown)."""
    from pwtf.mesh.ground_truth import object_surface

    world = schemas.load(world_json, schemas.World)
    o = next((o for o in world.objects if o.name == name), None)
    return None if o is None else object_surface(Path(world_json).parent, o)


def segment_metrics(seg, world_json, count: int = 20_000) -> dict:
    """Per named object: precision / recall / F-score at 5 mm of its segmented (open) surface
    against the true surface, within the true object's bounds grown by 3 cm."""
    from pwtf.mesh.metrics import surface_metrics

    out = {}
    for k, c in enumerate(seg.objects):
        gt = true_surface(world_json, c.name)
        if gt is None:
            out[c.name] = {"note": "no ground-truth object of this name"}
            continue
        m = surface_metrics(seg.object_mesh(k), gt, (gt.bounds[0] - 0.03, gt.bounds[1] + 0.03), count=count)
        out[c.name] = {
            key: m[key] for key in ("precision", "recall", "fscore", "accuracy_mm", "completeness_mm")
        }
    return out
