"""The VLM critic: typed protocol, prompt templates, OpenAI-compatible backend, response cache,
and the ``random`` / ``oracle`` stand-ins. Importing this package does not import ``openai``.

Usage::

    from pwtf.vlm import CriticConfig, OpenAIConfig, make_critic

    critic = make_critic(CriticConfig(
        backend="openai",  # or "random" (negative control) / "oracle" (needs score_fn)
        openai=OpenAIConfig(model="gpt-4o"),  # key from $OPENAI_API_KEY; base_url for local servers
        cache_dir="data/vlm_cache",  # replay an episode offline with cache_mode="replay"
    ))
    subtasks = critic.decompose(instruction, views).items
    view = critic.choose_view(instruction, subtasks[0], views_by_name, forbidden=previous_view).name
    picks = critic.pick_best_many(instruction, subtasks[0], groups)  # one CEM iteration
    elites = [group_offsets[g] + p.index for g, p in enumerate(picks)]
    critic.write_transcript(episode_dir / "vlm.json")  # every answer with its request_hash

``python -m pwtf.vlm.probe --base-url URL --model NAME`` checks that a server really sees images.
"""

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
