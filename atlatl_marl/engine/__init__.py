"""The rules engine: the Atlatl combat model with no gym, torch or SB3 code.

* :mod:`.hexgrid`: map geometry (offsets, neighbours, distances, hex names);
* :mod:`.rules`: names, rule tables and the rule kernels;
* :mod:`.state`: a game's arrays as named tuples (``GameStatic``, ``GameDynamic``) and their one builder;
* :mod:`.game`: the Python faces ``Game``, ``GameState`` and ``Event``;
* :mod:`.scenario`: scenarios, the paper's generator and Atlatl's ``.scn`` files;
* :mod:`.random_stream`: numpy's game generator, bit for bit, for compiled loops;
* :mod:`.compile`: ``@kernel``, compiling rules with numba (or not).
"""

from atlatl_marl.engine.game import Event, Game, GameState
from atlatl_marl.engine.scenario import Scenario, ScenarioError, UnitSpec, generate, load_scenario, save_scenario

__all__ = ["Event", "Game", "GameState", "Scenario", "ScenarioError", "UnitSpec", "generate", "load_scenario",
           "save_scenario"]
