from __future__ import annotations

import numpy as np
import pytest

from pwtf.vlm import OpenAIConfig, OpenAICritic

H, W = 24, 32


def scene(seed: int, marker: bool = False) -> np.ndarray:
    """A small noisy grey image; ``marker`` plants a red 6x6 square."""
    rng = np.random.default_rng(seed)
    img = rng.integers(60, 180, size=(H, W, 3), dtype=np.uint8)
    img[..., 0] = np.minimum(img[..., 0], 150)  # no stray strong reds
    if marker:
        img[8:14, 10:16] = (255, 0, 0)
    return img


@pytest.fixture
def make_critic_for():
    """OpenAICritic against a FakeVLM with fast timings."""

    def make(server, **overrides) -> OpenAICritic:
        cfg = dict(
            model=server.model,
            base_url=server.base_url,
            timeout_s=5.0,
            max_retries=3,
            backoff_s=0.01,
            backoff_max_s=0.2,
            max_reasks=2,
            concurrency=4,
        )
        cfg.update(overrides)
        return OpenAICritic(OpenAIConfig(**cfg))

    return make
