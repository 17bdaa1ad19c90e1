"""A trained network as an interchangeable policy: ``make_policy("model:PATH")`` (or the older
``dqn:PATH``), ``atlatl pit --blue model:PATH``.

The policy builds its own observation from the game state (from the side of the faction on
move, so one model plays either colour) and plays the learner's interface it was trained with
(the paper's: each unit once per phase, in unit order). It plays DQN models by their Q-values
and PPO models by their actor's logits, greedily. :meth:`ModelPolicy.act_batch` answers many
games' decisions with one forward pass, and :func:`atlatl_marl.play.batched.pit_batched` plays
thousands of games in lockstep so that evaluation is not bound by single-state inference. The
file format: :mod:`atlatl_marl.learn.model_file`.
"""

from __future__ import annotations

import os
import sys
import weakref

import numpy as np

from atlatl_marl.engine.game import GameState
from atlatl_marl.engine.rules import FACTIONS, NUM_ACTIONS_RING2, SKIP
from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import display_name, read_json_file
from atlatl_marl.learn.model_file import ModelError, load_model
from atlatl_marl.envs.stacking import FrameHistory
from policies.turns import TurnMemory


#: Largest description (``model.json``) read beside a model file for :func:`trained_for`.
MAX_DESCRIPTION_BYTES = 4 * 1024 * 1024
#: The notes already printed in this process (each once, however many policies play the model).
_NOTED: set[str] = set()


def trained_for(path) -> dict | None:
    """What the description beside the model file ``path`` says it was trained for:
    ``{"learner": "blue" | "red", "sizes": [L, ...] or None (a scenario), "scenario": ...}``,
    from ``NAME.json`` beside ``NAME.pt`` or the run folder's ``model.json``; None when neither
    is there or readable. (Only for the note of :class:`ModelPolicy`: loading never reads it.)"""
    from atlatl_marl.learn.checkpoints import METADATA_FILE

    stem = os.path.splitext(os.fspath(path))[0]
    for candidate in (stem + ".json", os.path.join(os.path.dirname(os.fspath(path)), METADATA_FILE)):
        if not os.path.isfile(candidate):
            continue
        try:
            meta = read_json_file(candidate, MAX_DESCRIPTION_BYTES, "model description", AtlatlError)
        except AtlatlError:
            return None
        if not isinstance(meta, dict) or meta.get("learner") not in FACTIONS:
            return None
        sizes = meta.get("mixed_sizes") or ([meta["size"]] if meta.get("size") is not None else None)
        if sizes is not None and not all(isinstance(L, int) and not isinstance(L, bool) for L in sizes):
            return None
        return {"learner": meta["learner"], "sizes": sizes, "scenario": meta.get("scenario")}
    return None


def _sizes_text(sizes) -> str:
    return "L = " + ", ".join(str(L) for L in sizes)


class _PerGame:
    """Per game and faction: the paper's once-per-unit bookkeeping and the frame history."""

    def __init__(self, stack: int):
        self.turns = TurnMemory()
        self.history = FrameHistory(stack)


class ModelPolicy:
    """Greedy play of a trained network (Q-values, or logits for a PPO actor)."""

    name = "model"

    def __init__(self, path=None, seed=None, device: str = "cpu", mask: bool | None = None,
                 threads: int | None = None, network=None, config: dict | None = None):
        """Load ``path``, or wrap an in-memory ``network`` with its ``config``.

        ``mask`` (default: as trained) picks the argmax among legal actions only; otherwise an
        illegal argmax does nothing, as in the paper. ``threads`` sets torch's thread count.
        """
        import torch

        from atlatl_marl import observations as obs_module

        if threads is not None:
            torch.set_num_threads(int(threads))
        if network is None:
            if path is None:
                raise ValueError("give a model path or a network and its config")
            network, config = _loaded(path, device)
        self.path = None if path is None else os.fspath(path)
        self.net, self.config = network, config
        self.device = device
        self.mask = bool(config["masked"]) if mask is None else bool(mask)
        self.paper_interface = config["interface"] == "paper"
        self.stack = int(config["frame_stack"])
        self._observe = obs_module.OBSERVATIONS[config["observation"]][0]
        self._turns: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        shape = [int(s) for s in config["obs_shape"]]
        self.frame_shape = (shape[0] // self.stack, shape[1], shape[2])
        self.n_actions = int(config["n_actions"])
        self._label = "model" if path is None else display_name(path)
        self.trained = None if path is None else trained_for(path)
        self._seen_boards: set = set()

    def untrained_note(self, state: GameState) -> str | None:
        """One line when ``state`` is outside what the model was trained for (the other side, or
        a generated board of another size) but its observation fits the network, from the
        description beside its file; else None (a board whose observation does not fit is
        refused by the shape check instead)."""
        from atlatl_marl import observations as obs_module

        if self.trained is None:
            return None
        game, side = state.game, FACTIONS[state.faction_on_move]
        if tuple(obs_module.OBSERVATIONS[self.config["observation"]][1](game)) != self.frame_shape:
            return None
        trained_sizes = self.trained["sizes"]
        other_side = side != self.trained["learner"]
        other_size = trained_sizes is not None and not (game.width == game.height and game.width in trained_sizes)
        if not (other_side or other_size):
            return None
        trained = f"as {self.trained['learner']}" + (f" on {_sizes_text(trained_sizes)}" if trained_sizes else "")
        board = f"L = {game.width}" if game.width == game.height else f"a {game.width} x {game.height} board"
        return (f"note: {self._label} was trained {trained} and plays {side} on {board} here: its "
                f"{self.config['observation']} observation fits, but how well it plays there is untested")

    def _note_once(self, state: GameState) -> None:
        """Print :meth:`untrained_note` on stderr, once per process for each kind of board and side."""
        key = (state.faction_on_move, state.game.width, state.game.height)
        if key in self._seen_boards:
            return
        self._seen_boards.add(key)
        note = self.untrained_note(state)
        if note is not None and note not in _NOTED:
            _NOTED.add(note)
            print(note, file=sys.stderr, flush=True)

    def _check_fits(self, state: GameState, frame: np.ndarray | None = None) -> None:
        """ModelError (one line) unless this model can play ``state``'s game: the same number of
        actions, and observations of the shape it was trained on (so the same board size)."""
        game = state.game
        if game.num_actions != self.n_actions:
            why = " (it has units that act two hexes away)" if game.num_actions == NUM_ACTIONS_RING2 else ""
            raise ModelError(f"{self._label}: the model has {self.n_actions} actions, this game "
                             f"{game.num_actions}{why}; it cannot play it")
        if frame is not None and tuple(frame.shape) != self.frame_shape:
            raise ModelError(f"{self._label}: the model takes {self.config['observation']} observations of "
                             f"{' x '.join(map(str, self.frame_shape))}, this {game.width} x {game.height} board gives "
                             f"{' x '.join(map(str, frame.shape))}; a model plays boards of the size it was trained on")

    def check_fits(self, state: GameState) -> None:
        """ModelError (one line) unless this model can play ``state``'s game (its actions and its
        observation's shape); nothing is marked or remembered."""
        self._check_fits(state)
        self._check_fits(state, np.asarray(self._observe(state, state.faction_on_move), dtype=np.float32))

    def __repr__(self) -> str:
        return f"ModelPolicy({self.path!r})"

    def reset(self, seed=None) -> None:
        """Greedy play draws no random numbers; per-game bookkeeping is keyed by the state."""
        self._turns = weakref.WeakKeyDictionary()

    def _turns_for(self, state: GameState) -> _PerGame:
        per_state = self._turns.get(state)
        if per_state is None:
            per_state = self._turns[state] = {}
        faction = state.faction_on_move
        if faction not in per_state:
            per_state[faction] = _PerGame(self.stack)
        return per_state[faction]

    def act(self, state: GameState) -> int:
        return self.act_batch([state])[0]

    def act_batch(self, states: list[GameState], seeds=None) -> list[int]:
        """Decisions for many states (each with a unit on move) through one forward pass
        (``seeds``, each state's game's seed, are taken and not read: greedy play draws nothing)."""
        import torch

        actions = [SKIP] * len(states)
        pending, frames, undo = [], [], []
        for i, state in enumerate(states):
            if state.unit_on_move < 0:
                raise ValueError("the game is over: no unit is on move")
            self._check_fits(state)
            self._note_once(state)
            turns = self._turns_for(state)
            if self.paper_interface and turns.turns.had_turn(state):
                continue  # this unit had its turn this phase
            frame = np.asarray(self._observe(state, state.faction_on_move), dtype=np.float32)
            if frame.shape != self.frame_shape:
                self._check_fits(state, frame)  # before the turn is marked: a refusal changes nothing
            undo.append((turns, turns.turns.memory.copy(), list(turns.history.frames)))
            if self.paper_interface:
                turns.turns.mark(state)
            frames.append(turns.history.push(frame))
            pending.append(i)
        if not pending:
            return actions
        with torch.no_grad():
            scores = self.net(torch.from_numpy(np.stack(frames)).to(self.device)).cpu().numpy()
        if not np.isfinite(scores).all():
            for turns, memory, history in undo:  # a refusal marks no turn: a retry is refused again
                turns.turns.memory[:] = memory
                turns.history.frames = history
            raise ModelError(f"{self._label}: the network gives non-finite Q-values (NaN or infinity) "
                             "on this position; it cannot play")
        for row, i in zip(scores, pending):
            legal = states[i].legal_action_mask().astype(bool)
            if self.mask:
                row = np.where(legal, row, -np.inf)
            best = int(np.argmax(row))
            actions[i] = best if legal[best] else SKIP
        return actions


#: Networks loaded in this process, by file (its real path, size and modification time) and
#: device, newest last: the policies of one file share one network (a teacher's collection
#: worker builds one policy a game, and loaded a 137 MB model 16 times).
_LOADED: dict = {}
#: Files kept loaded at once.
LOADED_MODELS = 4


def _loaded(path, device: str):
    """``load_model(path, device)``, once a process for a file that has not changed since."""
    try:
        info = os.stat(path)
        key = (os.path.realpath(path), info.st_size, info.st_mtime_ns, device)
    except OSError:
        return load_model(path, device)  # load_model says what is wrong with it
    if key not in _LOADED:
        _LOADED[key] = load_model(path, device)
        while len(_LOADED) > LOADED_MODELS:
            _LOADED.pop(next(iter(_LOADED)))
    return _LOADED[key]


def make_model_policy(argument: str, seed=None) -> ModelPolicy:
    """Factory for the registered names ``model:PATH`` and ``dqn:PATH`` (one torch thread: pit
    runs one per worker); PATH may be a committed model's name, ``best-L5``
    (:mod:`atlatl_marl.learn.zoo`)."""
    from atlatl_marl.learn.zoo import resolve_model_name

    return ModelPolicy(resolve_model_name(argument), seed=seed, threads=1)


def make_az_policy(seed=None, model: str | None = None, sims: int = 16, rollouts: int = 4, mix: float | None = None,
                   c: float = 0.6, temperature: float = 1.0, rollout: str = "pass-agg", opponent: str = "search",
                   root: str = "puct", considered: int = 16, gumbel_scale: float = 1.0):
    """The ``az`` spec's policy: :class:`policies.search.guided.GuidedSearch` over a model's
    :class:`~atlatl_marl.learn.network_evaluator.NetworkEvaluator`; the model is loaded once a
    process."""
    import torch

    from atlatl_marl.learn.network_evaluator import guided_search
    from atlatl_marl.learn.zoo import resolve_model_name
    from policies.registry import AZ_OPTIONS

    if not model:
        raise ValueError("az needs a model: az:model=PATH (a model file, or a committed model's name such as best-L5)")
    torch.set_num_threads(1)
    net, config = _loaded(resolve_model_name(model), "cpu")
    if config.get("value_head") is None and not rollouts:
        raise ModelError(f"az: {model} has no value head: give the search play-outs, rollouts=N (N >= 1)")
    options = dict(sims=sims, rollouts=rollouts, mix=mix, c=c, temperature=temperature, rollout=rollout,
                   opponent=opponent, root=root, considered=considered, gumbel_scale=gumbel_scale)
    # the name: the model, the budget, and each other option that is not its default
    shown = [f"model={model}", f"sims={sims}", f"rollouts={rollouts}"]
    shown += [f"{o.name}={options[o.name]:g}" if isinstance(options[o.name], float) else f"{o.name}={options[o.name]}"
              for o in AZ_OPTIONS if o.name not in ("model", "sims", "rollouts") and options[o.name] != o.default]
    return guided_search(net, config, options, seed=seed, name="az:" + ",".join(shown))


__all__ = ["ModelPolicy", "make_az_policy", "make_model_policy"]
