"""The bounds of the named observations, for their observation spaces."""

from __future__ import annotations

import numpy as np

from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.observations.local import LOCAL_SHAPE
from atlatl_marl.observations.planes import CH_ENEMY_STRENGTH, CH_OWN_STRENGTH, CH_SCORE, SCORE_SCALE, global_shape

# --- Bounds, for observation spaces ---------------------------------------------------------

def _plane_bounds(shape, score_low: float, score_high: float, strength_high: float = 1.0):
    """``(low, high)`` float32 arrays of ``shape`` (channels first): every channel in [0, 1]
    but the score channel (``score_low..score_high``) and the strength channels (up to
    ``strength_high``)."""
    low = np.zeros(shape, dtype=np.float32)
    high = np.ones(shape, dtype=np.float32)
    low[CH_SCORE], high[CH_SCORE] = score_low, score_high
    high[CH_OWN_STRENGTH] = high[CH_ENEMY_STRENGTH] = strength_high
    return low, high


def global_bounds(game: Game, score_limit: float, strength_limit: float = rules.FULL_STRENGTH):
    """Bounds of :func:`global_observation` on ``game``'s board, for games whose ``|score|``
    stays within ``score_limit`` and whose units are at most ``strength_limit`` strong."""
    limit = score_limit / SCORE_SCALE
    return _plane_bounds(global_shape(game), -limit, limit, max(1.0, strength_limit / rules.FULL_STRENGTH))


def local_bounds(game: Game, score_limit: float, strength_limit: float = rules.FULL_STRENGTH):
    """Bounds of :func:`local_observation`: its cells are clipped at 1 from above, and a
    perimeter cell's score is the score times at most one weight (the paper's are <= 1) per hex."""
    return _plane_bounds(LOCAL_SHAPE, -score_limit / SCORE_SCALE * game.grid.size, 1.0)


#: Bounds of the named observations: ``function(game, score_limit, strength_limit) -> (low, high)``.
OBSERVATION_BOUNDS = {"global": global_bounds, "local": local_bounds}
