"""Pass-Agg, the paper's rule-based agent, exactly as Atlatl runs it (faction level).

Posture is "attack" when the faction's total effective strength is at least the enemy's, else
"defend". Going through the faction's units in unit order, the first unit that wants to act
does so: a unit with a fire target fires at one chosen uniformly at random; otherwise it moves
to its best move target (lowest hex score, first found on ties) if that scores strictly lower
than its current hex. When no unit wants to act, the faction passes.

A hex's score is the distance to the nearest effective enemy (attack posture only), then
``+=`` the distance to the nearest city (any owner); with neither term the hex is "never
better". Through the env's skip semantics Pass-Agg acts with the unit on move if it wants to
and skips it otherwise; the env asks skipped units again after every action, so every decision
re-reads the state (posture included), as Atlatl's does.
"""

from __future__ import annotations

import math

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.rules import (CLOCK_FACTION, CLOCK_ON_MOVE, SKIP, action_towards, draw_integer,
                                      faction_strength, fire_targets, move_targets)

from .base import SeededPolicy


@kernel(allocates=False)
def hex_score(hex_index, attack, me, distance, unit_faction, unit_hex, unit_alive, city_hexes):
    """Pass-Agg's score of a hex (lower is better); ``inf`` when it has no term at all."""
    score = 0.0
    terms = 0
    if attack:
        nearest = math.inf
        for v in range(unit_faction.shape[0]):
            if unit_alive[v] and unit_faction[v] != me:
                d = distance[hex_index, unit_hex[v]]
                if d < nearest:
                    nearest = d
        if nearest < math.inf:
            score = nearest
            terms += 1
    if city_hexes.shape[0] > 0:
        nearest = math.inf
        for h in city_hexes:
            d = distance[hex_index, h]
            if d < nearest:
                nearest = d
        score += nearest
        terms += 1
    return score if terms > 0 else math.inf


@kernel(allocates=False)
def pass_agg_decision(static, dynamic, rng, scratch):
    """Pass-Agg's action for the unit on move (``rng`` picks among several fire targets)."""
    unit_type, unit_faction, city_hexes = static.unit_type, static.unit_faction, static.city_hexes
    action_hexes, distance, num_actions = static.action_hexes, static.distance, static.num_actions
    unit_hex, unit_alive, occupant, clock = dynamic.unit_hex, dynamic.unit_alive, dynamic.occupant, dynamic.clock
    u = clock[CLOCK_ON_MOVE]
    here = unit_hex[u]
    n = fire_targets(u, unit_type, unit_faction, unit_hex, action_hexes, occupant, distance, scratch[0])
    if n > 0:
        pick = draw_integer(rng, 0, n) if n > 1 else 0
        return action_towards(here, unit_hex[scratch[0, pick]], action_hexes, num_actions)
    me = clock[CLOCK_FACTION]
    attack = faction_strength(me, static, dynamic) >= faction_strength(1 - me, static, dynamic)
    best_hex = -1
    best = hex_score(here, attack, me, distance, unit_faction, unit_hex, unit_alive, city_hexes)
    n = move_targets(here, unit_type[u], static.terrain, static.neighbours, occupant, scratch[0], scratch[1])
    for k in range(n):
        s = hex_score(scratch[0, k], attack, me, distance, unit_faction, unit_hex, unit_alive, city_hexes)
        if s < best:
            best_hex = scratch[0, k]
            best = s
    if best_hex < 0:
        return SKIP
    return action_towards(here, best_hex, action_hexes, num_actions)


class PassAgg(SeededPolicy):
    name = "pass-agg"

    def act(self, state: GameState) -> int:
        return int(state.run(pass_agg_decision, state.game.static, state.dynamic, self.rng, state._scratch))


__all__ = ["PassAgg", "pass_agg_decision", "hex_score"]
