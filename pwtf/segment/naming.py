"""Which candidate is which named object: the critic over numbered crops, or a point per name.

* Names come from ``SegmentConfig.movable``/``targets`` or, when those are empty, from the
  critic's ``list_movable_objects(instruction, front view)``.
* Each name is matched by the critic's ``pick_candidate(name, crops)`` over numbered crops of the
  candidates when it answers; when it declines (the ``oracle`` and ``random`` stand-ins without a
  configured answer, or a VLM that sees none of them), by the candidate nearest the point the
  config gives for it: ``segment.points`` (a 3-D point in the table frame) or ``segment.pixels``
  (a user's click in a keyframe). ``how`` in objects.json says which way each name was resolved.
* :func:`oracle_points` reads object positions from a synthetic world's ground truth. It is an
  **oracle** namer for tests and benchmarks (it stands in for a VLM pointing at the object) and is
  labelled as such wherever it is used; the stage itself never calls it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from pwtf.io import StageError
from pwtf.segment.config import SegmentConfig
from pwtf.segment.proposals import Candidate
from pwtf.segment.render import MeshRenderer, Render

STAGE = "segment"


def slug(name: str) -> str:
    """A file-safe form of an object name ('green cucumber' -> 'green_cucumber')."""
    out = re.sub(r"[^A-Za-z0-9_.-]+", "_", name.strip()).strip("._")
    return out or "object"


def object_names(
    instruction: str, critic, front: np.ndarray, cfg: SegmentConfig
) -> tuple[list[str], list[str]]:
    """(movable, targets) from the config, else from the critic."""
    if cfg.movable or cfg.targets:
        movable = list(dict.fromkeys(cfg.movable))
        return movable, list(dict.fromkeys(t for t in cfg.targets if t not in movable))
    if critic is None:
        raise StageError(
            STAGE,
            "no object names: segment.movable is empty and no critic was given",
            None,
            "set segment.movable (and segment.targets) or configure a critic",
        )
    ans = critic.list_movable_objects(instruction, front)
    movable = list(dict.fromkeys(n.strip() for n in ans.movable if n.strip()))
    targets = list(dict.fromkeys(n.strip() for n in ans.targets if n.strip() and n.strip() not in movable))
    return movable, targets


def crop(render: Render, faces: np.ndarray, size: int, margin: float = 0.35) -> np.ndarray:
    """A square crop of ``render`` around the pixels that see ``faces``, resized to ``size``."""
    from PIL import Image

    inside = np.isin(render.face, faces)
    h, w = render.face.shape
    if not inside.any():
        return np.asarray(Image.fromarray(render.rgb).resize((size, size)))
    vs, us = np.nonzero(inside)
    cu, cv = (us.min() + us.max()) / 2, (vs.min() + vs.max()) / 2
    half = max(us.max() - us.min(), vs.max() - vs.min(), 8) * (0.5 + margin)
    box = (int(cu - half), int(cv - half), int(cu + half) + 1, int(cv + half) + 1)
    img = Image.fromarray(render.rgb).crop(box)  # outside the image: black padding
    return np.asarray(img.resize((size, size), Image.BILINEAR))


def keyframe_point(pixel, cameras, renderer: MeshRenderer, name: str, path=None) -> np.ndarray:
    """The mesh point under a click ``[frame, u, v]`` in keyframe ``frame`` of ``cameras``."""
    if cameras is None:
        raise StageError(STAGE, f"segment.pixels['{name}'] needs cameras.json", path, "pass the cameras file")
    frame, u, v = int(pixel[0]), float(pixel[1]), float(pixel[2])
    if not 0 <= frame < len(cameras.frames):
        raise StageError(
            STAGE,
            f"segment.pixels['{name}']: keyframe {frame} does not exist ({len(cameras.frames)} frames)",
            path,
        )
    K = np.asarray(cameras.K, float)
    c2w = np.asarray(cameras.frames[frame].c2w, float)
    d = c2w[:3, :3] @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
    hit = renderer.cast(c2w[None, :3, 3], d[None])
    t = float(hit["t_hit"][0])
    if not np.isfinite(t):
        raise StageError(
            STAGE,
            f"segment.pixels['{name}']: the click at ({u:.0f}, {v:.0f}) in keyframe "
            f"{frame} does not hit the scene mesh",
            path,
            "click on the object",
        )
    return c2w[:3, 3] + t * d


FOOTPRINT_Z_MARGIN = 0.01
"""A click at most this far (m) below or above a candidate's height range still counts as inside it."""


def inside_footprint(point, vertices: np.ndarray, z_margin: float = FOOTPRINT_Z_MARGIN) -> bool:
    """Whether ``point`` lies over the convex hull of ``vertices`` seen from above (table frame)
    and within their height range (+- ``z_margin``): a click inside a basket or a bowl, whose
    mesh has walls but little floor, is on the object though no vertex is near it."""
    point = np.asarray(point, float)
    z = vertices[:, 2]
    if not (z.min() - z_margin <= point[2] <= z.max() + z_margin) or len(vertices) < 3:
        return False
    from scipy.spatial import Delaunay, QhullError

    try:
        return bool(Delaunay(vertices[:, :2]).find_simplex(point[:2]) >= 0)
    except (QhullError, ValueError):  # a degenerate (collinear) footprint
        return False


NEAR_VERTEX = 0.015
"""A candidate with a vertex this close (m) to a click is named by the nearest vertex alone."""


def nearest_candidate(point, candidates: list[Candidate], vertices: np.ndarray) -> tuple[int, float]:
    """(index, distance) of the candidate ``point`` names; (-1, inf) if there are none.

    The candidate with the vertex nearest the point, at that distance, when that vertex is within
    :data:`NEAR_VERTEX`; otherwise a candidate whose footprint holds the point
    (:func:`inside_footprint`: a click in the middle of a basket) at distance 0, the one with the
    nearest vertex first when several do; otherwise the nearest vertex's candidate again."""
    point = np.asarray(point, float)
    dists = [float(np.linalg.norm(vertices[c.vertices] - point, axis=1).min()) for c in candidates]
    if not candidates:
        return -1, np.inf
    order = np.argsort(dists, kind="stable")
    nearest = int(order[0])
    if dists[nearest] > NEAR_VERTEX:
        for i in order:
            c = candidates[int(i)]
            in_box = (c.bounds[0, :2] <= point[:2]).all() and (point[:2] <= c.bounds[1, :2]).all()
            if in_box and inside_footprint(point, vertices[c.vertices]):
                return c.index, 0.0
    return candidates[nearest].index, dists[nearest]


def assign_names(
    names: list[tuple[str, str]],
    candidates: list[Candidate],
    renders: list[Render],
    vertices: np.ndarray,
    critic,
    cfg: SegmentConfig,
    points: dict[str, np.ndarray],
    path=None,
    notes: dict[str, str] | None = None,
) -> dict[str, dict]:
    """name -> {candidate, how, detail}; sets ``name``/``role`` on the chosen candidates.

    A name that cannot be matched is an error that names it (``notes``: name -> why no candidate
    could be grown from its point, appended to that error)."""
    notes = notes or {}
    out: dict[str, dict] = {}
    crops = None
    for name, role in names:
        idx, how, declined = None, None, ""
        if critic is not None and candidates:
            if crops is None:
                crops = [crop(renders[c.best_view], c.faces, cfg.crop_size) for c in candidates]
            ans = critic.pick_candidate(name, crops)
            if ans.index is not None and 0 <= ans.index < len(candidates):
                idx = int(ans.index)
                how = {
                    "how": "critic",
                    "critic": getattr(critic, "critic_name", ""),
                    "reasoning": ans.reasoning,
                }
            else:
                declined = ans.reasoning or "no pick"
        if idx is None and name in points:
            idx, dist = nearest_candidate(points[name], candidates, vertices)
            if idx < 0 or dist > cfg.point_max_distance:
                raise StageError(
                    STAGE,
                    f"object '{name}' was not found: no segmented candidate within "
                    f"{cfg.point_max_distance * 100:.0f} cm of its point {np.round(points[name], 3).tolist()}"
                    + (f" (nearest {dist * 100:.1f} cm)" if idx >= 0 else " (no candidates at all)")
                    + (f"; {notes[name]}" if name in notes else ""),
                    path,
                    "check the point / click, or lower segment.min_height for flat objects",
                )
            how = {"how": "point", "distance_m": dist}
            if critic is not None:
                how["critic_declined"] = declined or "no candidates to show"
        if idx is None:
            if not candidates:
                raise StageError(
                    STAGE,
                    f"object '{name}' was not found: the mesh has no object candidates above the table",
                    path,
                    "check the scene mesh (mesh stage) and segment.min_height",
                )
            if critic is None:
                raise StageError(
                    STAGE,
                    f"object '{name}': no point for it and no critic to pick its crop",
                    path,
                    f"set segment.points['{name}'] or configure a critic",
                )
            raise StageError(
                STAGE,
                f"object '{name}' was not found: the critic picked none of the "
                f"{len(candidates)} candidate crops ({declined[:200]})",
                path,
                f"set segment.points['{name}'] to point at it, or check the scene mesh",
            )
        cand = candidates[idx]
        if cand.name:
            raise StageError(
                STAGE,
                f"objects '{cand.name}' and '{name}' were matched to the same candidate {idx}",
                path,
                "give each object its own point, or check the critic's picks",
            )
        cand.name, cand.role = name, role
        out[name] = {"candidate": idx, **how}
    return out


def oracle_points(world_json) -> dict[str, list[float]]:
    """ORACLE (reads ground truth; tests and benchmarks only): name -> centre of each task object's
    true surface in the table frame, as if a VLM had pointed at it."""
    import pybullet as p
    import trimesh

    from pwtf import schemas

    world = schemas.load(world_json, schemas.World)
    out = {}
    for o in world.objects:
        if o.role in ("table", "board"):
            continue
        centre = np.zeros(3)
        if o.mesh:
            mesh = trimesh.load(Path(world_json).parent / o.mesh, force="mesh")
            centre = mesh.bounds.mean(0)
        R = np.array(p.getMatrixFromQuaternion(o.pose.quaternion)).reshape(3, 3)
        out[o.name] = (np.asarray(o.pose.position) + R @ centre).tolist()
    return out


def naming_critic(critic_cfg: dict | None):
    """The critic that names objects, from ``SegmentConfig.critic`` (None or empty: none).

    The ``oracle`` stand-in is built with a constant score: it answers no naming question (it has
    no eyes), so the configured points / clicks decide."""
    if not critic_cfg:
        return None
    from pwtf.vlm import make_critic

    try:
        return make_critic(dict(critic_cfg), score_fn=lambda _outcome: 0.0)
    except (TypeError, ValueError) as exc:
        raise StageError(
            STAGE, f"bad segment.critic: {exc}", None, "check segment.critic against CriticConfig"
        ) from exc
