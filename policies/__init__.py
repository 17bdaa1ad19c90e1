"""Interchangeable policies, looked up by name (the CLI and Python take the same names).

>>> from policies import make_policy
>>> blue = make_policy("pass-agg", seed=1)

Names: ``pass-agg``, ``random`` (Atlatl's random actor), ``random-uniform`` (the learner's
7-action interface played at random), ``dqn:PATH`` (a trained model file; torch is imported
only when such a policy is built).
"""

from __future__ import annotations

from typing import Callable

from .base import Policy, SeededPolicy
from .pass_agg import PassAgg
from .random_actor import RandomActor, RandomUniform

_REGISTRY: dict[str, Callable[..., Policy]] = {
    "pass-agg": PassAgg,
    "random": RandomActor,
    "random-uniform": RandomUniform,
}
#: Prefixed names (``prefix:ARGUMENT``), e.g. a trained model file.
_PREFIXED: dict[str, Callable[..., Policy]] = {}


def register(name: str, factory: Callable[..., Policy], prefixed: bool = False) -> None:
    """Add a policy factory; ``factory(seed=...)`` (or ``factory(argument, seed=...)`` when prefixed)."""
    (_PREFIXED if prefixed else _REGISTRY)[name] = factory


def _make_dqn(argument: str, seed=None) -> Policy:
    from atlatl_marl.learn.model_policy import make_dqn_policy  # torch loads only when a dqn policy is built

    return make_dqn_policy(argument, seed=seed)


register("dqn", _make_dqn, prefixed=True)


def policy_names() -> list[str]:
    return sorted(_REGISTRY) + [f"{p}:..." for p in sorted(_PREFIXED)]


def make_policy(name: str, seed=None) -> Policy:
    """Build the policy called ``name``; raise ValueError naming the choices otherwise."""
    if name in _REGISTRY:
        return _REGISTRY[name](seed=seed)
    prefix, sep, argument = name.partition(":")
    if sep and prefix in _PREFIXED:
        return _PREFIXED[prefix](argument, seed=seed)
    raise ValueError(f"unknown policy {name!r}; choose one of: {', '.join(policy_names())}")


__all__ = ["Policy", "SeededPolicy", "PassAgg", "RandomActor", "RandomUniform", "make_policy",
           "policy_names", "register"]
