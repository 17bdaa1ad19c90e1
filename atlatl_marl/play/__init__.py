"""Playing games between policies: one game (:mod:`.games`), many over several processes
(:mod:`.pit`), whole games inside one compiled call (:mod:`.compiled`), and many games in
lockstep for batched policies (:mod:`.batched`)."""

from atlatl_marl.engine.source import ScenarioSource
from atlatl_marl.play.games import GameRecord, game_rng, play_game, start_game
from atlatl_marl.play.pit import PitResult, pit

__all__ = ["GameRecord", "PitResult", "ScenarioSource", "game_rng", "pit", "play_game", "start_game"]
