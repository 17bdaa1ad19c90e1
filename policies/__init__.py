"""Interchangeable policies, looked up by name (the CLI and Python take the same names).

>>> from policies import make_policy
>>> blue = make_policy("pass-agg", seed=1)

Names: ``pass-agg``, ``random`` (Atlatl's random actor), ``random-uniform`` (the learner's
7-action interface played at random), ``model:PATH`` or ``dqn:PATH`` (a trained model file,
DQN or PPO).

Built-in policies live in this package and depend on the rules alone. Policies of the layers
above (a trained model needs torch) are registered by an entry point, a ``"module:function"``
string that is imported only when such a policy is built, the way Gymnasium registers its
environments; so ``atlatl pit --blue pass-agg`` never imports torch, and this package never
imports the layers above it.
"""

from __future__ import annotations

import importlib
from typing import Callable, Union

from .base import Policy, SeededPolicy
from .pass_agg import PassAgg
from .random_actor import RandomActor, RandomUniform

#: A factory, or the ``"module:function"`` entry point of one.
Factory = Union[Callable[..., Policy], str]

_REGISTRY: dict[str, Factory] = {
    "pass-agg": PassAgg,
    "random": RandomActor,
    "random-uniform": RandomUniform,
}
#: Prefixed names (``prefix:ARGUMENT``), e.g. a trained model file.
_PREFIXED: dict[str, Factory] = {
    "model": "atlatl_marl.learn.model_policy:make_model_policy",
    "dqn": "atlatl_marl.learn.model_policy:make_model_policy",
}


def register(name: str, factory: Factory, prefixed: bool = False) -> None:
    """Add a policy factory: ``factory(seed=...)``, or ``factory(argument, seed=...)`` when
    prefixed; a ``"module:function"`` string is imported when the policy is first built."""
    (_PREFIXED if prefixed else _REGISTRY)[name] = factory


def _resolve(factory: Factory) -> Callable[..., Policy]:
    if isinstance(factory, str):
        module, _, function = factory.partition(":")
        return getattr(importlib.import_module(module), function)
    return factory


def policy_names() -> list[str]:
    return sorted(_REGISTRY) + [f"{p}:..." for p in sorted(_PREFIXED)]


def compiled_policy_names() -> tuple[str, ...]:
    """The registered names whose policy runs inside compiled loops (its class has a ``fast_kind``)."""
    return tuple(name for name, factory in _REGISTRY.items()
                 if not isinstance(factory, str) and getattr(factory, "fast_kind", None) is not None)


def is_model_name(name: str) -> bool:
    """Whether ``name`` names a trained model (a policy that answers in batches)."""
    return name.partition(":")[0] in ("model", "dqn") and ":" in name


def make_policy(name: str, seed=None) -> Policy:
    """Build the policy called ``name``; raise ValueError naming the choices otherwise."""
    if name in _REGISTRY:
        return _resolve(_REGISTRY[name])(seed=seed)
    prefix, sep, argument = name.partition(":")
    if sep and prefix in _PREFIXED:
        return _resolve(_PREFIXED[prefix])(argument, seed=seed)
    raise ValueError(f"unknown policy {name!r}; choose one of: {', '.join(policy_names())}")


__all__ = ["Policy", "SeededPolicy", "PassAgg", "RandomActor", "RandomUniform", "compiled_policy_names", "is_model_name", "make_policy",
           "policy_names", "register"]
