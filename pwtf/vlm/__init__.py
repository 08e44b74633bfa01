"""The VLM critic: typed protocol, prompt templates, OpenAI-compatible backend, response cache,
and the ``random`` / ``oracle`` stand-ins. Importing this package does not import ``openai``."""

from pwtf.vlm.base import BaseCritic
from pwtf.vlm.cache import CachedCritic, ResponseCache
from pwtf.vlm.errors import CacheMissError, VLMError
from pwtf.vlm.factory import CriticConfig, make_critic
from pwtf.vlm.openai_critic import OpenAIConfig, OpenAICritic
from pwtf.vlm.parsers import ParseError
from pwtf.vlm.protocol import (
    ActionSubspace,
    BestPick,
    CandidatePick,
    Confirmation,
    Critic,
    ObjectList,
    Result,
    SubtaskChoice,
    Subtasks,
    Verdict,
    ViewChoice,
)
from pwtf.vlm.simple import Defaults, OracleCritic, RandomCritic

__all__ = [
    "ActionSubspace",
    "BaseCritic",
    "BestPick",
    "CacheMissError",
    "CachedCritic",
    "CandidatePick",
    "Confirmation",
    "Critic",
    "CriticConfig",
    "Defaults",
    "ObjectList",
    "OpenAIConfig",
    "OpenAICritic",
    "OracleCritic",
    "ParseError",
    "RandomCritic",
    "ResponseCache",
    "Result",
    "Subtasks",
    "SubtaskChoice",
    "VLMError",
    "Verdict",
    "ViewChoice",
    "make_critic",
]
