"""The built-in policies as compiled kernels, chosen by a number: what the compiled game loops
and the lockstep vector env call for every decision of a built-in side.

Each built-in policy class carries its ``fast_kind``; :func:`policy_decision` dispatches on it
to the same kernel the class's ``act`` calls, so a policy plays the same whether it is asked
from Python or from a compiled loop.
"""

from __future__ import annotations

from atlatl_marl.engine.compile import COMPILED, kernel

from .pass_agg import pass_agg_decision
from .random_actor import random_actor_decision, random_uniform_decision

PASS_AGG, RANDOM, RANDOM_UNIFORM = 0, 1, 2


@kernel(allocates=False)
def policy_decision(kind, static, dynamic, rng, memory, mask, scratch):
    """The built-in policy ``kind``'s action for the unit on move."""
    if kind == PASS_AGG:
        return pass_agg_decision(static, dynamic, rng, scratch)
    if kind == RANDOM:
        return random_actor_decision(static, dynamic, rng, mask, scratch)
    return random_uniform_decision(static, dynamic, rng, memory, mask, scratch)


def compiled_kinds(blue, red):
    """(blue kind, red kind) when both policies can run in a compiled loop, else None."""
    kinds = (getattr(blue, "fast_kind", None), getattr(red, "fast_kind", None))
    if not COMPILED or None in kinds:
        return None
    return kinds
