"""Pass-Agg, the paper's rule-based agent, exactly as Atlatl runs it (faction level).

Posture is "attack" when the faction's total effective strength is at least the enemy's, else
"defend". Going through the faction's units in unit order, the first unit that wants to act
does so: a unit with a fire target fires at one chosen uniformly at random; otherwise it moves
to its best move target (lowest hex score, first found on ties) if that scores strictly lower
than its current hex. When no unit wants to act, the faction passes.

Through the env's skip semantics this is: act with the unit on move if it wants to, else skip
it. The env revisits skipped units after every action, so every decision re-reads the state
(posture included), as Atlatl's does.
"""

from __future__ import annotations

import math

import numpy as np

from atlatl_marl.rules import SKIP, GameState

from .base import SeededPolicy


def hex_score(hex_index: int, attack: bool, enemy_hexes: np.ndarray, city_hexes: np.ndarray,
              distance: np.ndarray) -> float:
    """Distance to the nearest enemy (attack posture only), then ``+=`` distance to the nearest
    city; ``inf`` ("never better") when neither term exists."""
    score = 0.0
    terms = 0
    if attack and len(enemy_hexes):
        score = float(distance[hex_index, enemy_hexes].min())
        terms += 1
    if len(city_hexes):
        score += float(distance[hex_index, city_hexes].min())
        terms += 1
    return score if terms else math.inf


def pass_agg_action(state: GameState, rng: np.random.Generator) -> int:
    """Pass-Agg's decision about the unit on move."""
    u = state.unit_on_move
    game = state.game
    fire = state.fire_targets(u)
    if fire:
        target = fire[int(rng.integers(len(fire)))] if len(fire) > 1 else fire[0]
        return action_towards(state, u, int(state.unit_hex[target]))
    me = state.faction_on_move
    attack = state.faction_strength(me) >= state.faction_strength(1 - me)
    enemies = state.unit_alive & (game.unit_faction != me)
    enemy_hexes = state.unit_hex[enemies]
    distance = game.grid.distance
    best_hex, best = -1, hex_score(int(state.unit_hex[u]), attack, enemy_hexes, game.city_hexes, distance)
    for h in state.move_targets(u):
        s = hex_score(h, attack, enemy_hexes, game.city_hexes, distance)
        if s < best:
            best_hex, best = h, s
    if best_hex < 0:
        return SKIP
    return action_towards(state, u, best_hex)


def action_towards(state: GameState, unit: int, hex_index: int) -> int:
    """The action index of ``unit`` that points at ``hex_index`` (within two steps)."""
    row = state.game.grid.action_hexes[state.unit_hex[unit], : state.game.num_actions - 1]
    hits = np.flatnonzero(row == hex_index)
    if not len(hits):
        raise ValueError(f"hex {hex_index} is not within the action space of unit {unit}")
    return int(hits[0]) + 1


class PassAgg(SeededPolicy):
    name = "pass-agg"

    def act(self, state: GameState) -> int:
        return pass_agg_action(state, self.rng)
