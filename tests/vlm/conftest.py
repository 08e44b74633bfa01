from __future__ import annotations

import pytest

from pwtf.vlm import OpenAIConfig, OpenAICritic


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
