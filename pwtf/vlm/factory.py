"""``make_critic``: a critic from a small config (Hydra/OmegaConf-friendly: plain fields)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from pwtf.vlm.base import BaseCritic
from pwtf.vlm.cache import CACHE_MODES, CachedCritic, ResponseCache
from pwtf.vlm.openai_critic import OpenAIConfig, OpenAICritic
from pwtf.vlm.simple import Defaults, OracleCritic, RandomCritic

BACKENDS = ("openai", "oracle", "random")


@dataclass
class CriticConfig:
    """Which critic to build and how to cache it."""

    backend: str = "openai"
    """``openai`` (any chat-completions server), ``oracle`` (argmax of the planner's score
    function) or ``random`` (uniform, seeded: the negative control)."""
    cache_dir: str | None = None
    """Folder of the response cache; ``None`` = no cache (``oracle`` is never cached)."""
    cache_mode: str = "read_write"
    """``read_write``, ``replay`` (misses are errors) or ``off``."""
    seed: int = 0
    """Seed of the ``random`` critic."""
    openai: OpenAIConfig = field(default_factory=OpenAIConfig)
    """Settings of the ``openai`` backend."""
    defaults: Defaults = field(default_factory=Defaults)
    """Answers of ``oracle`` / ``random`` to the calls they do not decide."""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"critic backend must be one of {BACKENDS}, not {self.backend!r}")
        if self.cache_mode not in CACHE_MODES:
            raise ValueError(f"cache_mode must be one of {CACHE_MODES}, not {self.cache_mode!r}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CriticConfig:
        """Build from a plain mapping (e.g. ``OmegaConf.to_container(cfg.critic)``); unknown keys
        are errors."""
        data = _plain(data)
        _check_keys(cls, data)
        if isinstance(data.get("openai"), Mapping):
            _check_keys(OpenAIConfig, data["openai"])
            data["openai"] = OpenAIConfig(**data["openai"])
        if isinstance(data.get("defaults"), Mapping):
            _check_keys(Defaults, data["defaults"])
            data["defaults"] = Defaults(**data["defaults"])
        return cls(**data)


def _plain(data: Mapping[str, Any]) -> dict[str, Any]:
    """A plain dict of ``data`` (OmegaConf nodes are resolved and converted)."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(data, DictConfig):
        return OmegaConf.to_container(data, resolve=True)  # type: ignore[return-value]
    return dict(data)


def _check_keys(cls: type, data: Mapping[str, Any]) -> None:
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys {unknown}; known: {sorted(known)}")


def make_critic(
    cfg: CriticConfig | Mapping[str, Any], score_fn: Callable[[Any], float] | None = None
) -> BaseCritic:
    """The configured critic, wrapped in the response cache when ``cache_dir`` is set.

    ``score_fn`` (outcome -> progress) is required for the ``oracle`` backend. The oracle is not
    cached (its answers depend on ``score_fn``, which cannot be hashed, and cost nothing); wrap it
    in :class:`~pwtf.vlm.cache.CachedCritic` by hand if an episode must be replayed without it.
    """
    if not isinstance(cfg, CriticConfig):
        cfg = CriticConfig.from_dict(cfg)
    critic: BaseCritic
    if cfg.backend == "openai":
        critic = OpenAICritic(cfg.openai)
    elif cfg.backend == "random":
        critic = RandomCritic(cfg.seed, cfg.defaults)
    else:
        if score_fn is None:
            raise ValueError("the oracle critic needs score_fn (the task's progress measure)")
        critic = OracleCritic(score_fn, cfg.defaults)
    if cfg.cache_dir is not None and cfg.cache_mode != "off" and cfg.backend != "oracle":
        critic = CachedCritic(critic, ResponseCache(cfg.cache_dir, cfg.cache_mode))
    return critic
