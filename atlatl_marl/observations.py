"""Observations as pure functions of a game state and the observing faction.

Every observation starts from :func:`hex_planes`, the paper's 18 channels as one value per hex,
seen from the observer's side (own/enemy), so one policy can play either colour:

====  =========================================================================
 ch   meaning
====  =========================================================================
 0    the unit on move (when it is the observer's)
 1    the observer's units that can still act this phase
 2    legal targets of the unit on move (move targets and hexes it can fire at)
 3    own unit strength (0..1 of full strength)
 4    enemy unit strength (0..1)
 5-8  unit type: infantry, mechinf, armor, artillery (either faction)
 9-13 terrain: clear, water, rough, marsh, urban
 14   cities the observer owns
 15   cities the enemy owns
 16   phase indicator, ``0.9 ** phases_complete`` (Atlatl's), on every hex
 17   score / 1000 from the observer's side, on every hex
====  =========================================================================

:func:`global_observation` lays the planes out as the board, ``18 x H x W``.
"""

from __future__ import annotations

import numpy as np

from . import rules
from .rules import GameState

NUM_CHANNELS = 18
CH_ON_MOVE = 0
CH_CAN_ACT = 1
CH_LEGAL = 2
CH_OWN_STRENGTH = 3
CH_ENEMY_STRENGTH = 4
CH_UNIT_TYPE = 5  # 5..8, in rules.UNIT_TYPES order
CH_TERRAIN = 9  # 9..13, in rules.TERRAINS order (``unused`` has no channel)
CH_OWN_CITY = 14
CH_ENEMY_CITY = 15
CH_PHASE = 16
CH_SCORE = 17
CHANNEL_NAMES = (
    "unit on move", "can still act", "legal targets", "own strength", "enemy strength",
    "infantry", "mechinf", "armor", "artillery",
    "clear", "water", "rough", "marsh", "urban",
    "own cities", "enemy cities", "phase", "score",
)
PHASE_DECAY = 0.9
SCORE_SCALE = 1000.0


def hex_planes(state: GameState, faction: int) -> np.ndarray:
    """The 18 channels, one value per hex (``float32``, shape ``(18, num_hexes)``)."""
    game = state.game
    planes = np.zeros((NUM_CHANNELS, game.grid.size), dtype=np.float32)
    for t in range(rules.UNUSED):
        planes[CH_TERRAIN + t] = game.terrain == t
    alive = np.flatnonzero(state.unit_alive)
    hexes = state.unit_hex[alive]
    own = game.unit_faction[alive] == faction
    strength = state.unit_strength[alive] / rules.FULL_STRENGTH
    planes[CH_OWN_STRENGTH, hexes[own]] = strength[own]
    planes[CH_ENEMY_STRENGTH, hexes[~own]] = strength[~own]
    planes[CH_UNIT_TYPE + game.unit_type[alive], hexes] = 1.0
    owner = state.city_owner[game.city_hexes]
    planes[CH_OWN_CITY, game.city_hexes[owner == faction]] = 1.0
    planes[CH_ENEMY_CITY, game.city_hexes[owner == 1 - faction]] = 1.0
    planes[CH_PHASE] = PHASE_DECAY ** state.phases_complete
    planes[CH_SCORE] = (state.score if faction == rules.BLUE else -state.score) / SCORE_SCALE
    u = state.unit_on_move
    if u >= 0 and state.faction_on_move == faction:
        planes[CH_ON_MOVE, state.unit_hex[u]] = 1.0
        for v in alive[own]:
            if state.can_act(int(v)):
                planes[CH_CAN_ACT, state.unit_hex[v]] = 1.0
        planes[CH_LEGAL, state.move_targets(u)] = 1.0
        targets = state.fire_targets(u)
        planes[CH_LEGAL, state.unit_hex[targets]] = 1.0
    return planes


def global_observation(state: GameState, faction: int) -> np.ndarray:
    """The paper's global observation, ``float32`` of shape ``(18, H, W)``."""
    game = state.game
    return hex_planes(state, faction).reshape(NUM_CHANNELS, game.height, game.width)


def global_shape(game: rules.Game) -> tuple[int, int, int]:
    return NUM_CHANNELS, game.height, game.width


#: Observation functions by name: ``(function(state, faction), shape(game))``.
OBSERVATIONS = {
    "global": (global_observation, global_shape),
}
