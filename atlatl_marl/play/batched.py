"""Many games in lockstep, so that policies which answer a batch of states at once (a network's
forward pass) are asked once per round for all the games waiting on them.

:func:`pit_batched` plays the same games as :func:`atlatl_marl.play.pit.pit` (same seeds, same
scores); policies without ``act_batch`` are asked game by game in between.
"""

from __future__ import annotations

from atlatl_marl.play.games import start_game
from atlatl_marl.play.pit import GameTally, pit
from policies import is_model_name, make_policy

#: Default number of games evaluated in lockstep by :func:`pit_batched`.
DEFAULT_BATCH = 256


class _Slot:
    __slots__ = ("index", "state", "players")

    def __init__(self, index, state, players):
        self.index, self.state, self.players = index, state, players


def pit_batched(blue, red, source, games: int, seed: int = 0, batch: int = DEFAULT_BATCH,
                progress: bool | None = None, warm_up: bool = True):
    """Like :func:`atlatl_marl.play.pit` (same games, same seeds, same scores), with up to
    ``batch`` games in lockstep: every policy that has ``act_batch`` answers all of them with one
    forward pass per round. ``blue``/``red`` are policy names or built policies; a built
    policy without ``act_batch`` is used for one game at a time only when ``batch == 1``."""
    batch = max(1, min(int(batch), games))

    def build(spec):
        return make_policy(spec) if isinstance(spec, str) else spec

    shared = [build(blue), build(red)]
    if isinstance(blue, str) and isinstance(red, str) and warm_up:
        # game 0 once, off the clock, with the policies just built (a model is loaded once): a
        # first run's compiling is not counted in the speed
        pit_batched(shared[0], shared[1], source, 1, seed, batch=1, progress=False, warm_up=False)
    batched = [hasattr(p, "act_batch") for p in shared]
    for side, spec in enumerate((blue, red)):
        if not batched[side] and not isinstance(spec, str) and batch > 1:
            raise ValueError("a policy object without act_batch needs batch=1; pass its name instead")
    spare: list[list] = [[], []]  # per-game instances of unbatched policies, reused across games

    def players_for(blue_seed, red_seed):
        players = []
        for side, game_seed in ((0, blue_seed), (1, red_seed)):
            if batched[side]:
                p = shared[side]  # deterministic; its per-game bookkeeping is keyed by the state
            else:
                p = spare[side].pop() if spare[side] else (shared[side] if batch == 1 else build((blue, red)[side]))
                p.reset(game_seed)
            players.append(p)
        return players

    def start(i) -> _Slot:
        game, rng = start_game(source, seed, i)  # as pit starts it: the same game
        return _Slot(i, game.new_initial_state(), players_for(rng, rng))

    next_game = 0
    active: list[_Slot] = []
    with GameTally(games, "batched pit", progress) as tally:
        while active or next_game < games:
            while len(active) < batch and next_game < games:
                active.append(start(next_game))
                next_game += 1
            waiting: dict[int, list[_Slot]] = {}
            still = []
            decisions = 0
            for slot in active:
                state = slot.state
                while state.unit_on_move >= 0 and not batched[state.faction_on_move]:
                    state.apply_action(slot.players[state.faction_on_move].act(state))
                    decisions += 1
                if state.unit_on_move < 0:
                    tally.add(slot.index, state.score, 0)
                    for side in (0, 1):
                        if not batched[side]:
                            spare[side].append(slot.players[side])
                    continue
                waiting.setdefault(state.faction_on_move, []).append(slot)
                still.append(slot)
            active = still
            for side, group in waiting.items():
                states = [slot.state for slot in group]
                for state, action in zip(states, shared[side].act_batch(states)):
                    state.apply_action(action)
                    decisions += 1
            tally.decisions += decisions
        return tally.result(_policy_label(blue), _policy_label(red), source, seed, 1)


def pit_specs(blue: str, red: str, source, games: int, seed: int = 0, workers: int = 1, batch: int = DEFAULT_BATCH,
              progress: bool | None = None):
    """The games ``atlatl pit`` plays for two specs: in lockstep batches when a side is a trained
    model (one process), else :func:`~atlatl_marl.play.pit.pit` over ``workers`` processes.
    Both give the same scores for the same games and seed."""
    if is_model_name(blue) or is_model_name(red):
        return pit_batched(blue, red, source, games, seed=seed, batch=batch, progress=progress)
    return pit(blue, red, source, games, seed=seed, workers=workers, progress=progress)


def _policy_label(spec) -> str:
    return spec if isinstance(spec, str) else getattr(spec, "name", type(spec).__name__)
