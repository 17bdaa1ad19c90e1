"""Interchangeable policies, built from a spec (the CLI and Python take the same specs).

>>> from policies import make_policy
>>> blue = make_policy("pass-agg", seed=1)
>>> red = make_policy("mcts:rollouts=200,rollout=pass-agg", seed=2)

A spec is ``NAME[:key=value,...]`` or ``model:PATH``; ``atlatl policies`` (or
:func:`describe_policies`) lists every policy and its options. The built-ins: ``pass-agg``,
``random`` (Atlatl's random actor), ``random-uniform`` (the learner's 7 actions at random),
``passive`` and ``shootback`` (Atlatl's), ``flat-mc`` and ``mcts`` (search on the compiled
engine); ``model:PATH`` (or ``dqn:PATH``) is a trained model file.

Looking a spec up imports nothing heavy: a policy's module (numba's kernels, torch for a model)
is imported when the policy is first built, and the classes below are imported on first use.
"""

from __future__ import annotations

import importlib

from .registry import (Option, PolicyEntry, canonical_spec, compiled_policy_names, describe_policies, entries,
                       is_model_name, lockstep_opponent, make_policy, parse_spec, policy_names, register)

#: Classes importable from here, each from its module on first use (``from policies import PassAgg``).
_LAZY = {"Policy": "base", "SeededPolicy": "base", "PassAgg": "pass_agg", "RandomActor": "random_actor",
         "RandomUniform": "random_actor", "Passive": "simple_ais", "Shootback": "simple_ais",
         "FlatMonteCarlo": "search", "UCTSearch": "search"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["Option", "canonical_spec", "PolicyEntry", "compiled_policy_names", "describe_policies", "entries", "is_model_name",
           "lockstep_opponent", "make_policy", "parse_spec", "policy_names", "register", *_LAZY]
