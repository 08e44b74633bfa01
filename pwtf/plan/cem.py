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
from collections.abc import Callable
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
    """'simulate' (wall), 'critic' (wall); 'ik', 'step', 'render' (summed over rollouts)."""
    rollouts: int = 0
    truncated: int = 0
    scores: list[dict[str, float]] = field(default_factory=list)
    """Per iteration, when an ``evaluate`` function is given: mean score of all, scored and elite
    futures (diagnostics only; the critic never sees it)."""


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
) -> CemResult:
    """Run CEM from ``state_file`` with ``runner`` (:mod:`pwtf.sim.pool`) and ``critic``."""
    mean = np.zeros(ACTION_DIM) if init_mean is None else clip_action(init_mean)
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
    for it in range(cfg.iterations):
        actions = sample(rng, mean, cov if cfg.full_covariance else std, cfg.samples, cfg.full_covariance)
        t0 = time.perf_counter()
        results = runner.run(
            state_file, actions, view=view, size=cfg.render_size, render_truncated=render_all
        )
        t["simulate"] += time.perf_counter() - t0
        n_roll += len(results)
        n_trunc += sum(r.truncated for r in results)
        for r in results:
            for k in ("ik", "step", "render"):
                t[k] += r.timings_s.get(k, 0.0)
        idx = order_for_scoring(results, n_scored)
        groups = [idx[i : i + cfg.group] for i in range(0, len(idx), cfg.group)]
        blank = np.zeros((cfg.render_size, cfg.render_size, 3), np.uint8)
        images = [[results[i].image if results[i].image is not None else blank for i in g] for g in groups]
        outcomes = [[results[i].outcome() for i in g] for g in groups]
        t0 = time.perf_counter()
        picks = critic.pick_best_many(instruction, subtask, images, outcomes=outcomes)
        t["critic"] += time.perf_counter() - t0
        requests.extend(pk.request_hash for pk in picks if pk.request_hash)
        chosen = [g[min(max(pk.index, 0), len(g) - 1)] for g, pk in zip(groups, picks)]
        elites = actions[chosen]
        mean = elites.mean(0)
        if cfg.full_covariance:
            dev = elites - mean
            cov = dev.T @ dev / max(len(elites), 1) + np.diag(min_std**2)
            std = np.sqrt(np.diag(cov))
        else:
            std = np.maximum(elites.std(0), min_std)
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
    )
