"""One game between two policies, and where each game of a run comes from.

Game ``i`` of a run with seed ``S`` draws everything from one generator,
``default_rng([S, i])`` (:func:`game_rng`): first its scenario (for generated boards), then
every random decision of both policies, in the order the game makes them. Results therefore
do not depend on how games are spread over workers, and the compiled loop of
:mod:`atlatl_marl.play.compiled` (used when both policies are built-in) plays the very same games.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from atlatl_marl.engine.game import Game, GameState
from atlatl_marl.engine.source import ScenarioSource


def game_rng(seed: int, index: int) -> np.random.Generator:
    """The one generator of game ``index`` of a run seeded ``seed``."""
    return np.random.default_rng([int(seed), int(index)])


def start_game(source: ScenarioSource, seed: int, index: int) -> tuple[Game, np.random.Generator]:
    """Game ``index`` of a run seeded ``seed``: its game (the scenario drawn first from the
    game's generator) and that generator, which then feeds both policies (``policy.reset(rng)``)
    in the order the game asks them. Every player of runs (``pit``, batched pits, recordings)
    starts its games here, so they all play the same games."""
    rng = game_rng(seed, index)
    return source.game_for(rng), rng


@dataclass
class GameRecord:
    score: float
    decisions: int
    events: list = field(default_factory=list)


def play_game(state: GameState, blue, red, record: bool = False) -> GameRecord:
    """Play ``state`` to the end with the two policies (already reset). Returns blue's score."""
    players = (blue, red)
    decisions = 0
    events = []
    while state.unit_on_move >= 0:
        action = players[state.faction_on_move].act(state)
        event = state.apply_action(action)
        decisions += 1
        if record:
            events.append(event)
    return GameRecord(state.score, decisions, events)
