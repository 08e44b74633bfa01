"""The cross-entropy method over 7-D actions, with a critic choosing the elites.

One iteration: sample ``samples`` actions from the Gaussian, simulate them all from the current
state, take the first ``scored`` of them (non-truncated ones first, in sample order), render each
scored future from the chosen view, cut them into groups of ``group`` and let the critic pick the
best of each group. The picks are the elites; the Gaussian is refitted to them (diagonal, or full
covariance in the paper-code preset). After ``iterations`` the final mean is the action to execute.

All numbers are physical units (metres, radians, finger in [0, 1]); see :mod:`pwtf.sim.actions`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from pwtf.schemas import CemIteration, View
from pwtf.sim.actions import ACTION_DIM, RolloutResult, clip_action

_DEFAULT_INIT_STD = [0.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.5]
_DEFAULT_MIN_STD = [0.005, 0.005, 0.005, 0.01, 0.01, 0.01, 0.05]


@dataclass
class CemConfig:
    """CEM sampling (defaults: the paper's numbers)."""

    samples: int = 90
    """Actions simulated per iteration."""
    scored: int = 0
    """How many simulated futures are rendered and shown to the critic (the first ones, truncated
    rollouts last); 0 = all ``samples``, as in the paper; 36 of 81 in the paper's code."""
    group: int = 5
    """Futures per critic call; the critic's pick of each group is an elite."""
    iterations: int = 3
    """Refits of the Gaussian before the final mean is executed."""
    init_std: list[float] = field(default_factory=lambda: list(_DEFAULT_INIT_STD))
    """Initial standard deviation per dimension (m, m, m, rad, rad, rad, finger): half the bounds."""
    min_std: list[float] = field(default_factory=lambda: list(_DEFAULT_MIN_STD))
    """Floor on the refitted standard deviation (keeps the search alive with few elites)."""
    full_covariance: bool = False
    """Refit a full covariance (the paper's code) instead of a diagonal one."""
    render_size: int = 128
    """Width = height of the rendered futures, pixels."""
    refit: bool = True
    """Refit the Gaussian to the elites after each iteration (CEM). False = the paper's "w/o CEM"
    ablation: one iteration only (``iterations`` is ignored); the executed action is the mean of
    that first iteration's selections, without refitting or resampling."""
    keep_prompts: bool = True
    """Return each iteration's prompt grid (the scored futures in their groups, picks marked) in
    :attr:`CemResult.grids`, for the episode record."""

    def __post_init__(self):
        if self.samples < 1 or self.group < 1 or self.iterations < 1 or not 0 <= self.scored <= self.samples:
            raise ValueError(f"bad CEM sizes: {self}")
        if len(self.init_std) != ACTION_DIM or len(self.min_std) != ACTION_DIM:
            raise ValueError("init_std and min_std need 7 entries")


def paper_code_preset(**overrides) -> CemConfig:
    """The numbers of the paper's released code: 81 simulated, 36 scored in groups of 6 -> 6 elites,
    full covariance, 3 iterations."""
    kw = dict(samples=81, scored=36, group=6, iterations=3, full_covariance=True)
    kw.update(overrides)
    return CemConfig(**kw)


def small_preset(**overrides) -> CemConfig:
    """A cheap setting for tests and smoke runs: 20 samples, groups of 5, 2 iterations, 48 px."""
    kw = dict(samples=20, group=5, iterations=2, render_size=48)
    kw.update(overrides)
    return CemConfig(**kw)


@dataclass
class CemResult:
    action: list[float]
    """The final mean, clipped to the bounds."""
    iterations: list[CemIteration]
    requests: list[str]
    """Critic request hashes of every pick_best call."""
    timings_s: dict[str, float]
    """'simulate' (wall), 'critic' (wall); 'ik', 'step', 'capture', 'render' and the renderer's own
    phases (e.g. 'render_objects', 'render_gripper', 'composite'), summed over rollouts."""
    rollouts: int = 0
    truncated: int = 0
    scores: list[dict[str, float]] = field(default_factory=list)
    """Per iteration, when an ``evaluate`` function is given: mean score of all, scored and elite
    futures (diagnostics only; the critic never sees it)."""
    grids: list[np.ndarray] = field(default_factory=list)
    """Per iteration (with ``keep_prompts``): the prompt grid, one row per critic call (group),
    candidates numbered as in the prompt, each group's pick framed in green."""


def prompt_grid(groups: list[list[np.ndarray]], picks: list[int], pad: int = 2) -> np.ndarray:
    """The futures shown to the critic, one row per group, the pick of each row framed in green
    and every image numbered 1..n as the prompt numbers them (uint8 RGB)."""
    h, w = groups[0][0].shape[:2]
    cols = max(len(g) for g in groups)
    grid = np.full((len(groups) * (h + pad) + pad, cols * (w + pad) + pad, 3), 40, np.uint8)
    for r, (g, pk) in enumerate(zip(groups, picks)):
        for c, img in enumerate(g):
            y, x = pad + r * (h + pad), pad + c * (w + pad)
            tile = np.array(img[..., :3], np.uint8, copy=True)
            _digit_label(tile, c + 1)
            if c == pk:
                b = max(2, h // 32)
                tile[:b], tile[-b:], tile[:, :b], tile[:, -b:] = (
                    (0, 220, 0),
                    (0, 220, 0),
                    (0, 220, 0),
                    (0, 220, 0),
                )
            grid[y : y + h, x : x + w] = tile
    return grid


_DIGITS = {  # 3x5 bitmaps
    "0": "111101101101111",
    "1": "010110010010111",
    "2": "111001111100111",
    "3": "111001111001111",
    "4": "101101111001001",
    "5": "111100111001111",
    "6": "111100111101111",
    "7": "111001001001001",
    "8": "111101111101111",
    "9": "111101111001111",
}


def _digit_label(tile: np.ndarray, n: int) -> None:
    """Draw ``n`` in white on black in the tile's top-left corner (in place)."""
    s = max(1, tile.shape[0] // 40)
    text = str(n)
    box_h, box_w = 7 * s, (4 * len(text) + 1) * s
    tile[:box_h, :box_w] = 0
    for k, ch in enumerate(text):
        bits = np.array([int(b) for b in _DIGITS[ch]], bool).reshape(5, 3)
        glyph = np.kron(bits, np.ones((s, s), bool))
        y, x = s, (1 + 4 * k) * s
        tile[y : y + 5 * s, x : x + 3 * s][glyph] = 255


def sample(
    rng: np.random.Generator, mean: np.ndarray, cov_or_std: np.ndarray, n: int, full: bool
) -> np.ndarray:
    if full:
        x = rng.multivariate_normal(mean, cov_or_std, size=n, method="cholesky")
    else:
        x = mean + rng.standard_normal((n, ACTION_DIM)) * cov_or_std
    return np.stack([clip_action(a) for a in x])


def order_for_scoring(results: list[RolloutResult], scored: int) -> list[int]:
    """Indices of the futures to score: non-truncated first, then truncated, in sample order."""
    ok = [i for i, r in enumerate(results) if not r.truncated]
    bad = [i for i, r in enumerate(results) if r.truncated]
    return (ok + bad)[:scored]


def cem(
    runner,
    state_file,
    critic,
    instruction: str,
    subtask: str,
    view: View,
    cfg: CemConfig,
    rng: np.random.Generator,
    init_mean=None,
    evaluate: Callable[[RolloutResult], float] | None = None,
    fixed: Mapping[int, float] | None = None,
) -> CemResult:
    """Run CEM from ``state_file`` with ``runner`` (:mod:`pwtf.sim.pool`) and ``critic``.

    ``fixed``: action dimension -> value held in every sample and in the mean (the locked part of
    the action subspace: rotation 3-5, fingers 6); their recorded std is 0."""
    fixed = {int(k): float(v) for k, v in (fixed or {}).items()}
    locked = np.array(sorted(fixed), int)
    values = np.array([fixed[k] for k in locked.tolist()], float)

    def lock(x: np.ndarray) -> np.ndarray:
        if len(locked):
            x[..., locked] = values
        return x

    mean = lock(np.zeros(ACTION_DIM) if init_mean is None else clip_action(init_mean))
    std = np.asarray(cfg.init_std, float)
    min_std = np.asarray(cfg.min_std, float)
    cov = np.diag(std**2)
    iters: list[CemIteration] = []
    requests: list[str] = []
    scores: list[dict[str, float]] = []
    t = dict(simulate=0.0, critic=0.0, ik=0.0, step=0.0, render=0.0)
    n_roll = n_trunc = 0
    n_scored = cfg.scored or cfg.samples
    render_all = n_scored >= cfg.samples
    grids: list[np.ndarray] = []
    for it in range(cfg.iterations if cfg.refit else 1):
        actions = lock(
            sample(rng, mean, cov if cfg.full_covariance else std, cfg.samples, cfg.full_covariance)
        )
        t0 = time.perf_counter()
        results = runner.run(
            state_file, actions, view=view, size=cfg.render_size, render_truncated=render_all
        )
        t["simulate"] += time.perf_counter() - t0
        n_roll += len(results)
        n_trunc += sum(r.truncated for r in results)
        for r in results:
            for k, v in r.timings_s.items():
                t[k] = t.get(k, 0.0) + v
        idx = order_for_scoring(results, n_scored)
        groups = [idx[i : i + cfg.group] for i in range(0, len(idx), cfg.group)]
        blank = np.zeros((cfg.render_size, cfg.render_size, 3), np.uint8)
        images = [[results[i].image if results[i].image is not None else blank for i in g] for g in groups]
        outcomes = [[results[i].outcome() for i in g] for g in groups]
        t0 = time.perf_counter()
        picks = critic.pick_best_many(instruction, subtask, images, outcomes=outcomes)
        t["critic"] += time.perf_counter() - t0
        requests.extend(pk.request_hash for pk in picks if pk.request_hash)
        within = [min(max(pk.index, 0), len(g) - 1) for g, pk in zip(groups, picks)]
        chosen = [g[k] for g, k in zip(groups, within)]
        if cfg.keep_prompts and images:
            grids.append(prompt_grid(images, within))
        elites = actions[chosen]
        mean = elites.mean(0)
        if not cfg.refit:
            std = std.copy()  # w/o CEM: no refit; the record shows the sampling std unchanged
        elif cfg.full_covariance:
            dev = elites - mean
            cov = dev.T @ dev / max(len(elites), 1) + np.diag(min_std**2)
            std = np.sqrt(np.diag(cov))
        else:
            std = np.maximum(elites.std(0), min_std)
        mean = lock(mean)
        if len(locked):
            std = std.copy()
            std[locked] = 0.0  # recorded: these dimensions never vary
        iters.append(
            CemIteration(iteration=it, mean=mean.tolist(), std=std.tolist(), picks=[int(c) for c in chosen])
        )
        if evaluate is not None:
            s = [float(evaluate(r)) for r in results]
            scores.append(
                dict(
                    all=float(np.mean(s)),
                    scored=float(np.mean([s[i] for i in idx])),
                    elites=float(np.mean([s[i] for i in chosen])),
                )
            )
    return CemResult(
        action=clip_action(mean).tolist(),
        iterations=iters,
        requests=requests,
        timings_s=t,
        rollouts=n_roll,
        truncated=n_trunc,
        scores=scores,
        grids=grids,
    )
