"""The paper's 18 channels as one value per hex, from the observer's side (the table is in
:mod:`atlatl_marl.observations`), and the global observation that lays them out as the board."""

from __future__ import annotations

import numpy as np

from atlatl_marl.engine import rules
from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.game import Game, GameState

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
#: The channels that hold one value on every hex (the paper keeps them as planes).
CONSTANT_CHANNELS = (CH_PHASE, CH_SCORE)
PHASE_DECAY = 0.9
SCORE_SCALE = 1000.0

# --- The 18 planes --------------------------------------------------------------------------

@kernel
def fill_planes(planes, faction, static, dynamic, scratch):
    """Write ``faction``'s view into ``planes`` (zeros, ``(18, num_hexes)``): the 18 channels of
    :func:`hex_planes`. ``scratch`` is the rules' work space (``rules.new_scratch``).

    A kernel over the rules' ``static``/``dynamic`` named tuples (their fields are documented in
    :mod:`atlatl_marl.engine.state`), so that it compiles with them; "can still act" and the
    legal targets ask the rules' own ``can_act``, ``move_targets`` and ``fire_targets``. The one
    home of the planes: :func:`hex_planes` and the lockstep vector env both call it.
    """
    terrain, unit_type, unit_faction = static.terrain, static.unit_type, static.unit_faction
    unit_strength, unit_hex, unit_alive = dynamic.unit_strength, dynamic.unit_hex, dynamic.unit_alive
    city_hexes, city_owner, clock, score = static.city_hexes, dynamic.city_owner, dynamic.clock, dynamic.score
    occupant = dynamic.occupant
    phase = PHASE_DECAY ** clock[rules.CLOCK_PHASES]
    own_score = (score[0] if faction == rules.BLUE else -score[0]) / SCORE_SCALE
    for h in range(terrain.shape[0]):
        if terrain[h] < rules.UNUSED:
            planes[CH_TERRAIN + terrain[h], h] = 1.0
        planes[CH_PHASE, h] = phase
        planes[CH_SCORE, h] = own_score
    for u in range(unit_hex.shape[0]):
        if unit_alive[u]:
            h = unit_hex[u]
            side = CH_OWN_STRENGTH if unit_faction[u] == faction else CH_ENEMY_STRENGTH
            planes[side, h] = unit_strength[u] / rules.FULL_STRENGTH
            planes[CH_UNIT_TYPE + unit_type[u], h] = 1.0
    for k in range(city_hexes.shape[0]):
        h = city_hexes[k]
        if city_owner[h] == faction:
            planes[CH_OWN_CITY, h] = 1.0
        elif city_owner[h] != rules.NEUTRAL:
            planes[CH_ENEMY_CITY, h] = 1.0
    on_move = clock[rules.CLOCK_ON_MOVE]
    if on_move >= 0 and clock[rules.CLOCK_FACTION] == faction:
        planes[CH_ON_MOVE, unit_hex[on_move]] = 1.0
        for u in range(unit_hex.shape[0]):
            if rules.can_act(u, static, dynamic):
                planes[CH_CAN_ACT, unit_hex[u]] = 1.0
        n = rules.move_targets(unit_hex[on_move], unit_type[on_move], terrain, static.neighbours, occupant,
                               scratch[0], scratch[1])
        for i in range(n):
            planes[CH_LEGAL, scratch[0, i]] = 1.0
        n = rules.fire_targets(on_move, unit_type, unit_faction, unit_hex, static.action_hexes, occupant,
                               static.distance, scratch[0])
        for i in range(n):
            planes[CH_LEGAL, unit_hex[scratch[0, i]]] = 1.0


def hex_planes(state: GameState, faction: int) -> np.ndarray:
    """The 18 channels, one value per hex (``float32``, shape ``(18, num_hexes)``)."""
    game = state.game
    planes = np.zeros((NUM_CHANNELS, game.grid.size), dtype=np.float32)
    state.run(fill_planes, planes, int(faction), game.static, state.dynamic, rules.new_scratch(game.grid.size))
    return planes


def global_observation(state: GameState, faction: int) -> np.ndarray:
    """The paper's global observation, ``float32`` of shape ``(18, H, W)``."""
    game = state.game
    return hex_planes(state, faction).reshape(NUM_CHANNELS, game.height, game.width)


def global_shape(game: Game) -> tuple[int, int, int]:
    return NUM_CHANNELS, game.height, game.width
