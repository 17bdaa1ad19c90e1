"""A fixed rule's decision as chance: the outcomes of its one uniform draw.

Atlatl's combat is deterministic, so a built-in rule such as Pass-Agg (or shootback, or the
passive rule) is certain in all but one thing: where several enemy units are in range it fires
at one drawn uniformly. A search that models the other faction as such a rule (the exact
solver's expectimax, ``az``'s ``opponent=``) reads the rule's decisions about the unit on move
here: one decision where it draws nothing, else each fire target's, of weight ``1 / n`` each.
"""

from __future__ import annotations

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.rules import CLOCK_ON_MOVE, SKIP, action_towards, fire_targets

from ..kinds import BUILTIN_KINDS, OPPONENT_RULES, PASSIVE, SHOOTBACK
from ..pass_agg import pass_agg_decision
from ..simple_ais import shootback_decision

#: The rules a search can model the other faction as, by name.
RULES = {name: BUILTIN_KINDS[name] for name in OPPONENT_RULES}


@kernel(allocates=False)
def opponent_outcomes(kind, static, dynamic, rng, out, scratch):
    """The rule ``kind``'s decisions about the unit on move, each of weight ``1 / count``, into
    ``out``; returns their count. The rules' only draw is among several fire targets, listed in
    ``fire_targets``'s order (the order the rule draws from), so ``rng`` is never drawn from."""
    if kind == PASSIVE:
        out[0] = SKIP
        return 1
    u = dynamic.clock[CLOCK_ON_MOVE]
    n = fire_targets(u, static.unit_type, static.unit_faction, dynamic.unit_hex, static.action_hexes,
                     dynamic.occupant, static.distance, scratch[0])
    if n > 1:
        here = dynamic.unit_hex[u]
        for k in range(n):
            out[k] = action_towards(here, dynamic.unit_hex[scratch[0, k]], static.action_hexes, static.num_actions)
        return n
    if kind == SHOOTBACK:  # with at most one target the rule draws nothing
        out[0] = shootback_decision(static, dynamic, rng, scratch)
    else:
        out[0] = pass_agg_decision(static, dynamic, rng, scratch)
    return 1


__all__ = ["RULES", "opponent_outcomes"]
