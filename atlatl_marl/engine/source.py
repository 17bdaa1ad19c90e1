"""Where each game's scenario comes from: the paper's generator at one size, or one fixed
scenario. Every runner of games (envs, pits, training, sweeps, recordings) takes its games
from a :class:`ScenarioSource`, which is also the one place that checks that exactly one of
the two was given."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from atlatl_marl.engine.game import Game, score_limit
from atlatl_marl.engine.rules import FULL_STRENGTH
from atlatl_marl.engine.scenario import Scenario, generate, load_scenario, paper_scoring, unit_count_range


def require_one_source(size, scenario) -> None:
    """ValueError unless exactly one of ``size`` and ``scenario`` is given."""
    if (size is None) == (scenario is None):
        raise ValueError("give exactly one of size=L or scenario=PATH")


@dataclass(frozen=True)
class ScenarioSource:
    """The generator at ``size`` (a fresh board each game), or one fixed ``scenario``."""

    size: int | None = None
    scenario: Scenario | None = None

    def __post_init__(self):
        require_one_source(self.size, self.scenario)
        if self.size is not None:
            generate(self.size, 0)  # refuses a size the generator cannot draw, before any game

    @classmethod
    def of(cls, size: int | None = None, scenario: str | os.PathLike | Scenario | None = None) -> "ScenarioSource":
        """The source of ``size=L`` or ``scenario=`` (a ``.scn`` path, loaded here, or a Scenario)."""
        require_one_source(size, scenario)
        if isinstance(scenario, (str, os.PathLike)):
            scenario = load_scenario(scenario)
        return cls(size=None if size is None else int(size), scenario=scenario)

    def game_for(self, rng: np.random.Generator | None) -> Game:
        """Game of the next draw of ``rng`` (generated boards), or the fixed scenario's game."""
        if self.scenario is not None:
            return _fixed_game(self.scenario)
        assert self.size is not None  # a source holds exactly one of the two
        return Game(generate(self.size, rng))

    def score_limit(self) -> float:
        """The largest ``|score|`` any game from this source can reach (for bounded spaces)."""
        if self.scenario is not None:
            return _fixed_game(self.scenario).score_limit()
        max_phases, city_score, loss_penalty = paper_scoring(self.size)
        units = 2 * unit_count_range(self.size)[1]  # generated units are full-strength infantry
        return score_limit([FULL_STRENGTH] * units, loss_penalty, city_score, max_phases)

    def strength_limit(self) -> float:
        """The largest strength of any unit in a game from this source."""
        if self.scenario is not None:
            return max((float(u.strength) for u in self.scenario.units), default=0.0)
        return FULL_STRENGTH

    def describe(self) -> str:
        if self.scenario is None:
            return f"L={self.size}"
        return self.scenario.name or "scenario"


#: Fixed-scenario games kept built, newest last: the scenarios a process plays at a time (a pit's
#: one or two, a league's few). The cache used to keep every scenario ever played (about 130 kB a
#: file, never cleared).
GAME_CACHE_SIZE = 8
_GAME_CACHE: dict[int, Game] = {}


def _fixed_game(scenario: Scenario) -> Game:
    key = id(scenario)
    game = _GAME_CACHE.pop(key, None)
    if game is None or game.scenario is not scenario:
        game = Game(scenario)
    _GAME_CACHE[key] = game  # (re)inserted newest
    while len(_GAME_CACHE) > GAME_CACHE_SIZE:
        del _GAME_CACHE[next(iter(_GAME_CACHE))]
    return game
