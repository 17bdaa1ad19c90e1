"""The built-in policies as compiled kernels, chosen by a number: what the compiled game loops
and the lockstep vector env call for every decision of a built-in side.

The numbers are declared in :mod:`policies.kinds`; :func:`policy_decision` dispatches on them
to the same kernel the class's ``act`` calls, so a policy plays the same whether it is asked
from Python or from a compiled loop.
"""

from __future__ import annotations

from atlatl_marl.engine.compile import COMPILED, kernel
from atlatl_marl.engine.rules import CLOCK_FACTION, CLOCK_ON_MOVE, DID_ILLEGAL, SKIP, apply_decision

from .pass_agg import pass_agg_decision
from .random_actor import random_actor_decision, random_uniform_decision
from .simple_ais import shootback_decision

from .kinds import PASS_AGG, PASSIVE, RANDOM, RANDOM_UNIFORM, SHOOTBACK, UNKNOWN_KIND, compiled_kind


@kernel(allocates=False)
def policy_decision(kind, static, dynamic, rng, memory, mask, scratch):
    """The built-in policy ``kind``'s action for the unit on move; ``UNKNOWN_KIND`` (an illegal
    action) for a number that names no kernel, so a bad number ends a game as a bug."""
    if kind == PASS_AGG:
        return pass_agg_decision(static, dynamic, rng, scratch)
    if kind == RANDOM:
        return random_actor_decision(static, dynamic, rng, mask, scratch)
    if kind == PASSIVE:
        return SKIP
    if kind == SHOOTBACK:
        return shootback_decision(static, dynamic, rng, scratch)
    if kind == RANDOM_UNIFORM:
        return random_uniform_decision(static, dynamic, rng, memory, mask, scratch)
    return UNKNOWN_KIND


@kernel(allocates=False)
def play_loop(static, dynamic, rng, blue_kind, red_kind, memory, mask, scratch):
    """Decide and apply until the game is over; returns (blue's score, decisions taken).

    Returns -1 decisions when a policy chose an illegal action (a bug: raising here would
    need the reference counting this loop is compiled without).
    """
    clock, score = dynamic.clock, dynamic.score
    decisions = 0
    while clock[CLOCK_ON_MOVE] >= 0:
        faction = clock[CLOCK_FACTION]
        kind = blue_kind if faction == 0 else red_kind
        action = policy_decision(kind, static, dynamic, rng, memory[faction], mask, scratch)
        if apply_decision(action, static, dynamic, scratch)[0] == DID_ILLEGAL:
            return score[0], -1
        decisions += 1
    return score[0], decisions


def compiled_kinds(blue, red):
    """(blue kind, red kind) when both policies can run in a compiled loop, else None."""
    kinds = (compiled_kind(blue), compiled_kind(red))
    if not COMPILED or None in kinds:
        return None
    return kinds
