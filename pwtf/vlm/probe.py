"""Check that a chat-completions server really sees the images (``python -m pwtf.vlm.probe``).

A server can accept image parts and silently drop them (llama.cpp without its projector file
does). The probe sends groups of plain images, one of which carries a red square, and asks the
critic which future shows it; a model that sees images finds it every time, a blind one is right
about 1 in n. Nothing is cached.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from pwtf.vlm.openai_critic import OpenAIConfig, OpenAICritic

INSTRUCTION = "Find the image that shows a red square"
SUBTASK = "the red square is visible in the image"


@dataclass(frozen=True)
class ProbeReport:
    """Outcome of :func:`probe`."""

    trials: int
    """Groups sent."""
    correct: int
    """Groups where the marked image was picked."""
    fallbacks: int
    """Groups with no parsable answer."""
    seconds_per_call: float
    """Mean wall time of one call (re-asks included)."""
    usage: dict
    """The critic's counters after the probe (tokens, images, retries)."""

    @property
    def sees_images(self) -> bool:
        return self.correct == self.trials


def probe_images(rng: np.random.Generator, n: int, shape: tuple[int, int]) -> tuple[list[np.ndarray], int]:
    """``n`` grey noisy images; the one at the returned index has a red square."""
    h, w = shape
    images = [np.clip(rng.normal(128, 20, (h, w, 3)), 0, 255).astype(np.uint8) for _ in range(n)]
    k = int(rng.integers(n))
    s = max(4, min(h, w) // 4)
    y, x = int(rng.integers(0, h - s)), int(rng.integers(0, w - s))
    images[k][y : y + s, x : x + s] = (230, 20, 20)
    return images, k


def probe(
    critic: OpenAICritic, trials: int = 3, n: int = 4, shape: tuple[int, int] = (240, 320), seed: int = 0
) -> ProbeReport:
    """Send ``trials`` groups of ``n`` images and count how often the marked one is picked."""
    rng = np.random.default_rng(seed)
    correct = fallbacks = 0
    t0 = time.monotonic()
    for _ in range(trials):
        images, k = probe_images(rng, n, shape)
        pick = critic.pick_best(INSTRUCTION, SUBTASK, images)
        correct += int(pick.index == k and not pick.fallback)
        fallbacks += int(pick.fallback)
    return ProbeReport(trials, correct, fallbacks, (time.monotonic() - t0) / max(trials, 1), critic.usage())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pwtf.vlm.probe", description=__doc__.splitlines()[0])
    ap.add_argument("--base-url", required=True, help="server root ending in /v1")
    ap.add_argument("--model", required=True, help="model name the server serves")
    ap.add_argument("--api-key-env", default="OPENAI_API_KEY", help="env variable holding the key")
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--timeout-s", type=float, default=120.0)
    args = ap.parse_args(argv)
    cfg = OpenAIConfig(
        model=args.model, base_url=args.base_url, api_key_env=args.api_key_env, timeout_s=args.timeout_s
    )
    report = probe(OpenAICritic(cfg), trials=args.trials)
    print(json.dumps({**asdict(report), "sees_images": report.sees_images}, indent=2))
    return 0 if report.sees_images else 1


if __name__ == "__main__":
    sys.exit(main())
