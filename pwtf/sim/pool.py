"""Rollouts of many candidate actions from one state: serially or in a pool of worker processes.

Every runner (worker process or the serial path) loads the twin once, keeps its own pybullet
client, and simulates each candidate from the same starting state. The starting state travels as a
file: a compact state (``.json``, :mod:`pwtf.sim.state`: what moves, restored onto the loaded twin)
or pybullet's full ``.bullet`` (``p.saveBullet``, every collision shape included; still read). A
runner restores it once per new file, snapshots it in memory and restores that snapshot before
every candidate. Serial and pooled runs execute the same code
on identically loaded twins, so they give identical results (tested).

>>> with make_runner("twin.json", workers=2) as runner:           # doctest: +SKIP
...     results = runner.run("state.json", actions, view=view, size=128)
"""

from __future__ import annotations

import gzip
import multiprocessing as mp
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from pwtf.schemas import View
from pwtf.sim import state as compact
from pwtf.sim.actions import ActionConfig, RolloutResult, execute
from pwtf.sim.render import tiny_render
from pwtf.synth import world as W

RenderFn = Callable[..., np.ndarray]
"""``(tw, view, size) -> uint8 (size, size, 3)``; module-level so worker processes can import it."""


@dataclass
class PoolConfig:
    """How rollouts are parallelised."""

    workers: int = 2
    """Worker processes; 0 = serial in this process."""
    start_method: str = "spawn"
    """multiprocessing start method: 'spawn' (safe with pybullet clients open) or 'fork' (faster start)."""
    chunks_per_worker: int = 2
    """Candidates are sent in contiguous chunks; more chunks balance load, fewer cut overhead.
    Replaying measured per-rollout CPU times of 3 x 90 candidates on the ci twin, the workers are
    busy 96-98% of a batch's span with 2 (93% with 6, 98% with 12): the pool's low CPU share
    under load is the load, not the split."""


class Runner:
    """One twin, one pybullet client: simulates candidates from a state file."""

    def __init__(self, twin_json, action_cfg: ActionConfig | None = None, render_fn: RenderFn = tiny_render):
        from pwtf.twin.load import load

        self.tw = load(twin_json)
        self.action_cfg = action_cfg or ActionConfig()
        self.render_fn = render_fn
        self._state_file: str | None = None
        self._state_mtime: float | None = None
        self._state_id: int | None = None

    def use_state(self, state_file: str | os.PathLike | None) -> int:
        """Restore ``state_file`` (None = the twin as loaded) and return its in-memory snapshot.

        On a new start state a renderer with ``begin_state(tw)`` (:mod:`pwtf.sim.layered`) is told,
        with the world in that state, so it can reuse layers of what the candidates leave alone."""
        if state_file is None:
            if self._state_file is not None or self._state_mtime != -1:
                p.restoreState(stateId=self.tw.state_id, physicsClientId=self.tw.client)
                self._begin_state()
                self._state_file, self._state_mtime = None, -1
            return self.tw.state_id
        key, mtime = str(state_file), os.stat(state_file).st_mtime_ns
        if key != self._state_file or mtime != self._state_mtime:
            if self._state_id is not None:
                p.removeState(self._state_id, physicsClientId=self.tw.client)
            restore_state_file(self.tw, key)  # with the break-away joints (constraints are not state)
            self._state_id = p.saveState(physicsClientId=self.tw.client)
            self._state_file, self._state_mtime = key, mtime
            self._begin_state()
        return self._state_id

    def _begin_state(self) -> None:
        begin = getattr(self.render_fn, "begin_state", None)
        if begin is not None:
            begin(self.tw)

    def run(
        self, state_file, actions, view: View | None = None, size: int = 128, render_truncated: bool = False
    ) -> list[RolloutResult]:
        sid = self.use_state(state_file)
        out = []
        for a in np.asarray(actions, float).reshape(-1, 7):
            c0 = time.process_time()
            r = execute(self.tw, sid, a, self.action_cfg)
            if view is not None and (render_truncated or not r.truncated):
                t = time.perf_counter()
                r.image = self.render_fn(self.tw, view, size)
                r.timings_s["render"] = time.perf_counter() - t
                r.timings_s.update(getattr(self.render_fn, "last_timings", {}))
            r.timings_s["cpu"] = time.process_time() - c0  # this process's CPU: rollout + render
            out.append(r)
        return out

    def close(self) -> None:
        self.tw.close()


# ----------------------------------------------------------------------------- worker processes

_RUNNER: Runner | None = None


def _init_worker(twin_json, action_cfg, render_fn) -> None:
    global _RUNNER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _RUNNER = Runner(twin_json, action_cfg, render_fn)


def _run_chunk(args) -> list[RolloutResult]:
    assert _RUNNER is not None
    return _RUNNER.run(*args)


class SerialRunner:
    """The serial path: a :class:`Runner` in this process behind the pool's interface."""

    workers = 0

    def __init__(self, twin_json, action_cfg=None, render_fn: RenderFn = tiny_render):
        self.runner = Runner(twin_json, action_cfg, render_fn)

    def run(self, state_file, actions, view=None, size=128, render_truncated=False) -> list[RolloutResult]:
        return self.runner.run(state_file, actions, view, size, render_truncated)

    def close(self) -> None:
        self.runner.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RolloutPool:
    """Worker processes, each holding one loaded twin.

    Chunk ``j`` of a batch always goes to worker ``j % workers``, so every worker simulates the
    same candidates in the same order on every run. That pinning matters: pybullet carries some
    contact state across ``restoreState`` (a rollout's objects can differ by millimetres depending
    on what the same client simulated before), so a pool handing chunks to whichever worker is free
    would make a seeded planning step depend on scheduling."""

    def __init__(
        self, twin_json, cfg: PoolConfig | None = None, action_cfg=None, render_fn: RenderFn = tiny_render
    ):
        self.cfg = cfg or PoolConfig()
        if self.cfg.workers < 1:
            raise ValueError("RolloutPool needs workers >= 1 (use SerialRunner for 0)")
        self.workers = self.cfg.workers
        ctx = mp.get_context(self.cfg.start_method)
        self._conns = []
        self._procs = []
        for _ in range(self.workers):
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker_loop, args=(child, str(Path(twin_json)), action_cfg, render_fn), daemon=True
            )
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        # Wait until every worker has loaded its twin, so timings exclude start-up.
        for conn in self._conns:
            self._receive(conn)

    def _receive(self, conn):
        try:
            kind, payload = conn.recv()
        except EOFError as e:
            raise RuntimeError("a rollout worker process died (out of memory or killed)") from e
        if kind == "error":
            raise RuntimeError(f"a rollout worker failed: {payload}")
        return payload

    def run(self, state_file, actions, view=None, size=128, render_truncated=False) -> list[RolloutResult]:
        actions = np.asarray(actions, float).reshape(-1, 7)
        n = len(actions)
        if n == 0:
            return []
        k = max(1, min(n, self.workers * self.cfg.chunks_per_worker))
        bounds = np.linspace(0, n, k + 1).astype(int)
        sf = None if state_file is None else str(state_file)
        jobs = [
            (sf, actions[a:b], view, size, render_truncated) for a, b in zip(bounds[:-1], bounds[1:]) if b > a
        ]
        for j, job in enumerate(jobs):  # a pipe per worker keeps its chunks in order
            self._conns[j % self.workers].send(job)
        out: list[RolloutResult] = []
        for j in range(len(jobs)):
            out.extend(self._receive(self._conns[j % self.workers]))
        return out

    def close(self) -> None:
        for conn in self._conns:
            try:
                conn.send(None)
                conn.close()
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
        self._conns, self._procs = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _worker_loop(conn, twin_json, action_cfg, render_fn) -> None:
    """A worker: load the twin, then run the chunks it is sent, in order, until it gets None."""
    try:
        _init_worker(twin_json, action_cfg, render_fn)
        conn.send(("ok", os.getpid()))
    except Exception as e:  # noqa: BLE001 - reported to the parent, which raises
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            break
        try:
            conn.send(("ok", _run_chunk(job)))
        except Exception as e:  # noqa: BLE001
            conn.send(("error", f"{type(e).__name__}: {e}"))
    if _RUNNER is not None:
        _RUNNER.close()


def make_runner(
    twin_json,
    workers: int = 0,
    action_cfg: ActionConfig | None = None,
    render_fn: RenderFn = tiny_render,
    start_method: str = "spawn",
):
    """A :class:`SerialRunner` (``workers`` 0) or a :class:`RolloutPool`."""
    if workers <= 0:
        return SerialRunner(twin_json, action_cfg, render_fn)
    return RolloutPool(
        twin_json, PoolConfig(workers=workers, start_method=start_method), action_cfg, render_fn
    )


def save_state_file(tw, path) -> Path:
    """Write the twin's current simulator state to ``path`` for the runners: a compact state when
    ``path`` ends in ``.json`` (:func:`pwtf.sim.state.save_state`, a few KB), else a ``.bullet`` file
    with its break-away joints beside it (:func:`pwtf.synth.world.save_joint_states`)."""
    path = Path(path)
    lw = getattr(tw, "lw", tw)
    if path.suffix == compact.SUFFIX:
        return compact.save_state(lw, path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    W.save_joint_states(lw, path)  # break-away joints beside it (first: a reader sees new with new)
    p.saveBullet(str(tmp), physicsClientId=lw.client)
    os.replace(tmp, path)
    return path


def gz_path(state_file) -> Path:
    """Where a gzipped ``.bullet`` state of an episode planned before the compact states lies:
    beside it, ``.bullet.gz``."""
    state_file = Path(state_file)
    return state_file.with_name(state_file.name + ".gz")


def episode_state_file(states_dir, k: int) -> Path:
    """The state an episode saved after ``k`` executed steps (0 = the start): ``state_<k>.json``
    (compact), or, from an episode planned before those, ``state_<k>.bullet`` (restored as written
    or gzipped). The compact name when neither is there, so a missing state is named as the
    planner writes it now."""
    states_dir = Path(states_dir)
    new = states_dir / f"state_{k:03d}{compact.SUFFIX}"
    old = states_dir / f"state_{k:03d}.bullet"
    return old if not new.is_file() and state_file_exists(old) else new


def state_file_exists(state_file) -> bool:
    """Whether a saved state is there (a ``.bullet`` one also when gzipped)."""
    return Path(state_file).is_file() or gz_path(state_file).is_file()


def restore_state_file(tw, state_file) -> None:
    """Restore a state saved by :func:`save_state_file`: a compact one onto the loaded world
    (:func:`pwtf.sim.state.restore_state`), a ``.bullet`` one, as written or gzipped (read through a
    temporary file: pybullet restores only from a path), with the break-away joints saved beside
    it (:func:`pwtf.synth.world.restore_state_file`)."""
    state_file = Path(state_file)
    lw = getattr(tw, "lw", tw)
    if state_file.suffix == compact.SUFFIX:
        compact.restore_state(lw, state_file)
        return
    if state_file.is_file() or not gz_path(state_file).is_file():
        W.restore_state_file(lw, state_file)
        return
    with tempfile.TemporaryDirectory(prefix="pwtf-state-") as tmp:
        plain = Path(tmp) / state_file.name
        with gzip.open(gz_path(state_file), "rb") as src:
            plain.write_bytes(src.read())
        p.restoreState(fileName=str(plain), physicsClientId=lw.client)
    W.load_joint_states(lw, state_file)  # the joints file beside the original path


def results_equal(a: Sequence[RolloutResult], b: Sequence[RolloutResult]) -> bool:
    """Same outcomes: object poses, joints, robot state, truncation, grasp, trajectory."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if (
            x.state.to_dict() != y.state.to_dict()
            or x.truncated != y.truncated
            or x.reason != y.reason
            or x.grasped != y.grasped
            or x.trajectory != y.trajectory
        ):
            return False
    return True
