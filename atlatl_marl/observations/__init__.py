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

Channels 0-2 are filled only while the observer is on move, and always describe the unit on move.

:func:`global_observation` lays the planes out as the board, ``18 x H x W``.
:func:`local_observation` is the paper's contribution, ``18 x 7 x 7`` whatever the board: the
board to scale in the inner 5 x 5 around one unit, and the rest of the board folded into the 24
perimeter cells, one angular sector each, weighted by a piecewise-linear decay of distance.
The design, its conventions and its readings of the paper are in ``docs/observations.md``.

The package's modules: :mod:`.planes` (the channels, :func:`hex_planes`, the global observation),
:mod:`.decay` (the decay profiles), :mod:`.local` (the local window: frames, folding, centring,
:func:`local_observation`), :mod:`.bounds` (the observation spaces' bounds); everything is
importable from the package itself.
"""

from __future__ import annotations

from atlatl_marl.observations.planes import (CHANNEL_NAMES, CH_CAN_ACT, CH_ENEMY_CITY, CH_ENEMY_STRENGTH,
                                             CH_LEGAL, CH_ON_MOVE, CH_OWN_CITY, CH_OWN_STRENGTH, CH_PHASE,
                                             CH_SCORE, CH_TERRAIN, CH_UNIT_TYPE, CONSTANT_CHANNELS,
                                             NUM_CHANNELS, PHASE_DECAY, SCORE_SCALE, fill_planes,
                                             global_observation, global_shape, hex_planes)
from atlatl_marl.observations.decay import (CONTINUOUS_DECAY, DECAY_PROFILES, DecayProfile, PAPER_DECAY)
from atlatl_marl.observations.local import (CONSTANT_CHANNEL_RULES, INNER_HI, INNER_LO, LOCAL_ACTION_CELLS,
                                            LOCAL_CENTRE, LOCAL_NEIGHBOUR_CELLS, LOCAL_SHAPE, LOCAL_SIZE,
                                            LocalFrame, NUM_SECTORS, PERIMETER_BEARINGS, PERIMETER_CELLS,
                                            SECTOR_DEGREES, SECTOR_RULES, bearing_degrees, build_frame,
                                            centre_hex, centre_unit, default_centre_unit, fold_window,
                                            local_frame, local_observation, local_observer, local_shape,
                                            localize, sector_of)
from atlatl_marl.observations.local import _fold_numpy as _fold_numpy  # numpy's fold, which tests compare
from atlatl_marl.observations.bounds import (OBSERVATION_BOUNDS, global_bounds, local_bounds)

#: Observation functions by name: ``(function(state, faction), shape(game))``.
OBSERVATIONS = {
    "global": (global_observation, global_shape),
    "local": (local_observation, local_shape),
}


def register_observation(name: str, function, shape, bounds, replace: bool = False) -> None:
    """Add an observation under ``name``: ``function(state, faction)`` (a float array),
    ``shape(game)`` and ``bounds(game, score_limit, strength_limit) -> (low, high)``, as the
    built-in ones are. Every env takes it by name from then on (the lockstep env calls it on each
    game, since its kernels build only the built-in ones), and so do ``TrainConfig`` and
    ``atlatl train --obs``. ValueError for a name taken, unless ``replace``."""
    if name in OBSERVATIONS and not replace:
        raise ValueError(f"an observation {name!r} is registered already")
    OBSERVATIONS[name] = (function, shape)
    OBSERVATION_BOUNDS[name] = bounds


def unregister_observation(name: str) -> None:
    """Take the observation ``name`` out again (a test's toy one)."""
    OBSERVATIONS.pop(name, None)
    OBSERVATION_BOUNDS.pop(name, None)


#: The observation the envs, ``atlatl train`` and ``atlatl sweep`` use unless told otherwise:
#: the paper's local one.
DEFAULT_OBSERVATION = "local"

__all__ = ["CHANNEL_NAMES", "CH_CAN_ACT", "CH_ENEMY_CITY", "CH_ENEMY_STRENGTH", "CH_LEGAL", "CH_ON_MOVE",
           "CH_OWN_CITY", "CH_OWN_STRENGTH", "CH_PHASE", "CH_SCORE", "CH_TERRAIN", "CH_UNIT_TYPE",
           "CONSTANT_CHANNELS", "CONSTANT_CHANNEL_RULES", "CONTINUOUS_DECAY", "DECAY_PROFILES",
           "DEFAULT_OBSERVATION", "DecayProfile", "INNER_HI", "INNER_LO", "LOCAL_ACTION_CELLS", "LOCAL_CENTRE",
           "LOCAL_NEIGHBOUR_CELLS", "LOCAL_SHAPE", "LOCAL_SIZE", "LocalFrame", "NUM_CHANNELS", "NUM_SECTORS",
           "OBSERVATIONS", "OBSERVATION_BOUNDS", "PAPER_DECAY", "PERIMETER_BEARINGS", "PERIMETER_CELLS",
           "PHASE_DECAY", "SCORE_SCALE", "SECTOR_DEGREES", "SECTOR_RULES", "bearing_degrees", "build_frame",
           "centre_hex", "centre_unit", "default_centre_unit", "fill_planes", "fold_window", "global_bounds",
           "global_observation", "global_shape", "hex_planes", "local_bounds", "local_frame",
           "local_observation", "local_observer", "local_shape", "localize", "register_observation", "sector_of",
           "unregister_observation"]
