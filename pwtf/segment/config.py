"""Configuration of the segment stage (conf/segment/*.yaml maps onto :class:`SegmentConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class SegmentConfig:
    """How movable objects are found in the scene mesh, labelled and named. Lengths in metres."""

    # ------------------------------------------------------------------ what to look for
    movable: list[str] = field(default_factory=list)
    """Names of the objects the robot moves. Empty: ask the critic (``list_movable_objects``)."""
    targets: list[str] = field(default_factory=list)
    """Names of the objects the task refers to (a basket, a drum, a keyboard). ``movable`` and
    ``targets`` both empty: ask the critic."""
    points: dict[str, list[float]] = field(default_factory=dict)
    """name -> a 3-D point (table frame) on or near the object: names the candidate nearest to it
    instead of asking the critic. Tests fill it from the ground truth (an oracle, labelled so)."""
    layout: str = ""
    """Which entry of ``layouts`` the synthetic scenes' clicks come from: conf/objects sets it to
    ``board${scene.board.square_m}_scan${scan.board_square_m}`` (the chessboard moves a synthetic
    layout), and ``points`` to that entry's points by interpolation. Unused by the stage itself."""
    layouts: dict[str, Any] = field(default_factory=dict)
    """layout key -> {points: name -> click, joints: joint name -> click}, one per layout the
    profiles make (written by :mod:`pwtf.segment.scene_objects`). Unused by the stage itself."""
    pixels: dict[str, list[float]] = field(default_factory=dict)
    """name -> [keyframe index, u, v]: a click in a keyframe of cameras.json; the ray through it
    hits the mesh at the point used as in ``points``."""
    critic: dict = field(default_factory=lambda: {"backend": "oracle"})
    """pwtf.vlm.CriticConfig keys of the critic that names objects (``list_movable_objects`` when no
    names are configured, ``pick_candidate`` over numbered crops). ``oracle`` (the default) has no
    eyes: it declines every pick, so names fall back to ``points`` / ``pixels``; ``openai`` asks a
    VLM (cached in ``cache_dir`` like every critic call)."""
    allow_no_objects: bool = True
    """When nothing is named (the paper's "press spacebar": only the robot moves) the whole mesh
    stays background; False makes that an error."""
    point_max_distance: float = 0.05
    """A named point farther than this from every candidate means the object was not found
    (unless ``point_grow`` grows a candidate from it)."""
    point_grow: bool = True
    """When no candidate lies within ``point_max_distance`` of a name's point / click, grow one from
    it (:func:`pwtf.segment.proposals.grow_from_point`): the mesh above the table connected to the
    nearest above-table vertex within that distance, not in another candidate, within
    ``point_grow_radius`` of the point. Measured on ci cucumber_basket_s1: the cucumber was proposed
    and tracked, but a stray piece of the basket's label touched it, the two labels were merged
    and only the merged label's largest part (the basket) was kept. The click on bare table
    (nothing above it within ``point_max_distance``) stays an error. A candidate a click names by
    its footprint (:func:`pwtf.segment.naming.nearest_candidate`) and has none of itself over the
    click (an open container) is extended by its floor (:func:`pwtf.segment.proposals.add_floor`). Measured on default cucumber_basket_s0 (at
    879208f): the basket's floor joined the table through a gap at a wall's foot, the local table
    surface was fitted onto it, and the basket candidate (its walls) lay 6.8 cm from the click in
    its middle; named by its footprint, the walls alone gave the twin's basket F@5mm 0.78, IoU
    0.43, settling 258 mm; with the floor 0.94, 0.56, 0.06 mm. False: neither."""
    point_grow_radius: float = 0.2
    """The grown candidate keeps to this distance (m) of the point: a bound on its size."""

    # ------------------------------------------------------------------ orbit of renders
    views: int = 60
    """Number of orbit views rendered from the mesh (the paper renders ~100)."""
    width: int = 240
    """Width of the orbit renders, pixels."""
    height: int = 180
    """Height of the orbit renders, pixels."""
    fov_deg: float = 55.0
    """Horizontal field of view of the orbit renders."""
    elevations_deg: list[float] = field(default_factory=lambda: [25.0, 45.0, 65.0])
    """Camera elevations above the table plane; views are spread over these rings."""
    radius_factor: float = 2.2
    """Orbit radius in units of the radius of the stuff above the table (min ``min_radius``)."""
    min_radius: float = 0.45
    """Lower bound on the orbit radius."""

    # ------------------------------------------------------------------ table plane
    ransac_iterations: int = 300
    """RANSAC draws for the table plane."""
    ransac_threshold: float = 0.003
    """Inlier distance of a vertex to the plane."""
    max_tilt_deg: float = 20.0
    """The table plane's normal must be within this of +z (the table frame's up)."""
    seed: int = 0
    """Seed of every random choice (RANSAC)."""
    table_cell: float = 0.04
    """Heights are measured above the local table surface: the plane plus a per-cell (this size,
    m) median offset of the table vertices (a TSDF table is not flat). 0: above the plane."""
    noise_min_height: float = 4.0
    """``min_height`` is raised to this many times the measured table noise (robust spread of
    table vertices about the local surface) when that is larger: a noisy table does not count
    as 'above it'."""
    noise_grow_height: float = 3.0
    """``grow_height`` is raised to this many times the measured table noise when larger, so
    labels cannot grow across the table's own bumps."""

    # ------------------------------------------------------------------ proposals
    min_height: float = 0.003
    """Faces at least this far above the table plane are 'above it' in the 2-D masks (raised on a
    noisy table, ``noise_min_height``). Was 6 mm: on the ci meshes a 14 mm drum stick comes out
    mostly 3-10 mm high, 65 of its faces above 6 mm (play_drum_s1 / lowest_tune_s1 failed); 3 mm
    changed nothing on cucumber_basket_s1, pair_shoes_s1, unplug_charger_s2 (ci)."""
    grow_height: float = 0.0025
    """After voting, labels spread over mesh edges to vertices at least this far above the plane
    (recovers eroded borders and low parts such as a basket's floor)."""
    depth_edge: float = 0.015
    """Neighbouring pixels whose depths differ by more than this (metres, scaled by depth/0.5 m)
    are not connected in a 2-D mask (occlusion boundaries split objects)."""
    erode_px: int = 2
    """Masks are eroded by this many pixels before voting (the paper's code erodes too); a mask that
    erosion leaves under ``min_mask_px`` votes uneroded (thin objects)."""
    min_mask_px: int = 15
    """2-D masks smaller than this are ignored (was 30: a drum stick's pieces are 10-30 px)."""
    track_iou: float = 0.2
    """A view's mask joins the candidate whose faces it overlaps most if the IoU is at least this."""
    track_rings: int = 2
    """For tracking, a mask's faces are grown by this many rings of mesh neighbours (a render
    samples only some faces of a dense mesh; 0: off)."""
    track_overlap: float = 0.5
    """Failing that, it joins the candidate with the largest overlap coefficient (shared faces /
    the smaller face set) if that is at least this (0: off). A small object in a noisy TSDF mesh
    shows each view a different few faces: IoU stays low, yet one set lies mostly in the other."""
    vote_fraction: float = 0.5
    """A vertex takes a candidate's label if it is inside that candidate's masks in at least this
    fraction of the views that see it."""
    min_views_seen: int = 2
    """Vertices seen in fewer views are not labelled by voting."""
    min_candidate_faces: int = 80
    """Candidates with fewer faces after cleanup are dropped."""
    min_candidate_size: float = 0.015
    """Candidates whose largest extent is below this are dropped."""
    color_regions: bool = True
    """Also propose flat regions on the table whose colour differs from the table (a spill)."""
    color_threshold: float = 4.0
    """A table vertex is off-colour when one colour channel (smoothed) differs from the table's
    median by more than this many table spreads (robust MAD). Measured on clean_up seed 0: the tea
    spill sits at ~5.5, 99 % of the textured table below ~2.5 (the chessboard is off-colour too)."""
    color_chroma_threshold: float = 6.0
    """... or when its chromaticity (r, g, b over their sum, smoothed) differs from the table's
    median by more than this many table spreads in one channel (0: off): a spill of another hue
    on a textured table whose own patches differ in brightness only. Measured on ci clean_up_s4:
    the tea spill at 8.6 (3.8 by colour), the non-grey table's 99th percentile 7.3."""
    color_smooth_rings: int = 2
    """Vertex colours are averaged over this many rings of mesh neighbours first (texture noise)."""
    color_min_area: float = 0.0015
    """Flat colour regions smaller than this (m^2) are ignored."""
    max_color_candidates: int = 4
    """Keep at most this many colour regions: chromatic ones first, then grey ones, largest first
    within each."""
    color_min_chroma: float = 40.0
    """A colour region whose mean colour's chroma (max - min channel, 0-255) is below this is grey
    (the chessboard's squares, shadows) and ranked after the chromatic ones. Measured on ci
    clean_up_s1: the tea spill 115, the board's squares 2-4; the board made the 4 largest colour
    regions, so the spill was never proposed."""

    color_ring: float = 0.02
    """A colour region is compared with the table in a ring this wide around it (in the table
    plane; 0: no check): one whose median height over the fitted plane exceeds the ring's by more
    than ``color_max_step`` is a raised flat top, not a spill, and joins the geometry candidate it
    borders. A flat top of 12 x 9.6 cm at 4-8 mm lies within the table surface's band, so the local
    table surface is fitted onto it: its coloured top became a 'color' candidate and the object
    only its rim."""
    color_max_step: float = 0.003
    """That height step (m), raised to ``noise_min_height`` times the measured table noise."""

    split_touching: bool = True
    """When the clicks (``points`` / ``pixels``) of two or more named objects are nearest the same
    candidate (touching objects merged into one: a charger plugged into its power strip), split it
    between them along the surface (:func:`pwtf.segment.proposals.split_candidate`) instead of
    failing."""
    split_crease_weight: float = 20.0
    """In that split, a step across a crease (1 - cos of the angle between vertex normals) costs
    this many times more than a flat step, so the parts meet where the surfaces meet."""
    split_height_weight: float = 50.0
    """... and a step's height change (m) costs this many metres of path: parts follow height
    levels (a charger standing on its strip). Measured on ci unplug_charger_s2 (vertices within
    5 mm of the true surface, precision/recall): crease only (weight 100) charger 0.25/0.81,
    strip 0.37/0.73; with 50 x height charger 0.42/0.53, strip 0.41/0.93 (10: no change, 100:
    charger 0.46/0.36)."""

    # ------------------------------------------------------------------ naming and outputs
    crop_size: int = 160
    """Side of the numbered candidate crops shown to the critic."""
    patch_margin: float = 0.01
    """The table patch filled in under each object covers its footprint grown by this."""
    patch_spacing: float = 0.004
    """Grid spacing of the table patch."""
    preview_views: int = 3
    """Number of views in the segmentation picture."""

    def validate(self) -> None:
        if self.views < 4:
            raise ValueError(f"segment.views must be >= 4, got {self.views}")
        if self.width < 32 or self.height < 32:
            raise ValueError("segment.width/height must be >= 32")
        if not 0 < self.vote_fraction <= 1:
            raise ValueError(f"segment.vote_fraction must be in (0, 1], got {self.vote_fraction}")
        if self.min_height <= 0:
            raise ValueError("segment.min_height must be positive")
        if self.point_grow_radius <= 0:
            raise ValueError(f"segment.point_grow_radius must be positive, got {self.point_grow_radius}")
