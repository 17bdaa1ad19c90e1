"""A trained network as an interchangeable policy: ``make_policy("dqn:PATH")``, ``atlatl pit --blue dqn:PATH``.

The policy builds its own observation from the game state (from the side of the faction on
move, so one model plays either colour) and plays the learner's interface it was trained with
(the paper's: each unit once per phase, in unit order). :meth:`DQNPolicy.act_batch` answers many
games' decisions with one forward pass, and :func:`atlatl_marl.play.batched.pit_batched` plays thousands of games in
lockstep so that evaluation is not bound by single-state inference.

Model files
    ``torch.save`` of a plain dict: ``{"format", "format_version", "config", "state_dict"}``,
    where ``config`` holds only strings, numbers and lists and ``state_dict`` only tensors.
    :func:`load_model` reads it with ``torch.load(weights_only=True)``, which refuses any
    pickled object other than tensors and plain containers, so loading a model file does not
    run code from it. What loading trusts: that the file's numbers are the network you want to
    play; the config is validated (known network and observation names, bounded shapes) before
    anything is built. A JSON of how the model was trained sits beside it for people; loading
    does not read it. (Training checkpoints, by contrast, are for resuming your own runs.)
"""

from __future__ import annotations

import os
import weakref

import numpy as np

from atlatl_marl.engine.rules import SKIP, GameState

MODEL_FORMAT = "atlatl-marl-model"
MODEL_FORMAT_VERSION = 1
#: Largest board side and channel count a model file may ask for (guards hostile files).
MAX_MODEL_SIDE = 256
MAX_MODEL_CHANNELS = 4096
MAX_ACTIONS = 19
CONFIG_KEYS = ("algo", "observation", "obs_shape", "frame_stack", "n_actions", "net", "net_arch",
               "activation", "extractor_kwargs", "masked", "interface")


class ModelError(ValueError):
    """A model file that cannot be played; the message is one line."""


def save_model(path: str | os.PathLike, state_dict: dict, config: dict) -> None:
    """Write a model file (atomically: a kill mid-write leaves the old file)."""
    import torch

    missing = [k for k in CONFIG_KEYS if k not in config]
    if missing:
        raise ValueError(f"model config lacks {missing}")
    payload = {"format": MODEL_FORMAT, "format_version": MODEL_FORMAT_VERSION,
               "config": {k: config[k] for k in CONFIG_KEYS},
               "state_dict": {k: v.detach().cpu() for k, v in state_dict.items()}}
    tmp = f"{os.fspath(path)}.tmp"
    torch.save(payload, tmp)
    os.replace(tmp, path)


def _check_config(config, where: str) -> dict:
    from atlatl_marl import observations as obs_module
    from atlatl_marl.learn.nets import NETS

    if not isinstance(config, dict) or any(k not in config for k in CONFIG_KEYS):
        raise ModelError(f"{where}: the model config lacks some of {list(CONFIG_KEYS)}")
    shape = config["obs_shape"]
    if (not isinstance(shape, list) or len(shape) != 3 or not all(isinstance(s, int) for s in shape)
            or not 0 < shape[0] <= MAX_MODEL_CHANNELS or not all(0 < s <= MAX_MODEL_SIDE for s in shape[1:])):
        raise ModelError(f"{where}: bad obs_shape {shape!r}")
    if config["net"] not in NETS:
        raise ModelError(f"{where}: unknown net {config['net']!r}")
    if config["observation"] not in obs_module.OBSERVATIONS:
        raise ModelError(f"{where}: this install has no observation {config['observation']!r} "
                         f"(it has {sorted(obs_module.OBSERVATIONS)})")
    if not (isinstance(config["n_actions"], int) and 1 < config["n_actions"] <= MAX_ACTIONS):
        raise ModelError(f"{where}: bad n_actions {config['n_actions']!r}")
    if not (isinstance(config["frame_stack"], int) and config["frame_stack"] >= 1
            and shape[0] % config["frame_stack"] == 0):
        raise ModelError(f"{where}: bad frame_stack {config['frame_stack']!r}")
    arch = config["net_arch"]
    if not isinstance(arch, list) or not all(isinstance(a, int) and 0 < a <= MAX_MODEL_CHANNELS for a in arch):
        raise ModelError(f"{where}: bad net_arch {arch!r}")
    if config["activation"] not in ("relu", "tanh") or config["interface"] not in ("paper", "free"):
        raise ModelError(f"{where}: bad activation or interface")
    kwargs = config["extractor_kwargs"]
    if not isinstance(kwargs, dict) or not all(isinstance(v, int) for v in kwargs.values()) or \
            not set(kwargs) <= {"features_dim", "channels", "layers", "column_parity"}:
        raise ModelError(f"{where}: bad extractor_kwargs {kwargs!r}")
    return config


def build_network(config: dict):
    """The inference network (:class:`~atlatl_marl.nets.ActionValueNet`) a config describes."""
    from gymnasium import spaces

    from atlatl_marl.learn.nets import ActionValueNet

    space = spaces.Box(-np.inf, np.inf, shape=tuple(config["obs_shape"]), dtype=np.float32)
    return ActionValueNet(space, config["net"], config["n_actions"], config["net_arch"],
                          config["activation"], config["extractor_kwargs"])


def load_model(path: str | os.PathLike, device: str = "cpu"):
    """``(network, config)`` from a model file, loading weights only (see the module docstring)."""
    import torch

    where = os.fspath(path)
    try:
        payload = torch.load(where, map_location=device, weights_only=True)
    except FileNotFoundError:
        raise ModelError(f"{where}: no such model file") from None
    except Exception as exc:  # an unpickling refusal or a corrupt file
        raise ModelError(f"{where}: not a loadable weights-only model file ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != MODEL_FORMAT:
        raise ModelError(f"{where}: not an {MODEL_FORMAT} file")
    if payload.get("format_version") != MODEL_FORMAT_VERSION:
        raise ModelError(f"{where}: format version {payload.get('format_version')!r} is not {MODEL_FORMAT_VERSION}")
    config = _check_config(payload.get("config"), where)
    net = build_network(config)
    try:
        net.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise ModelError(f"{where}: weights do not fit the network ({str(exc).splitlines()[0]})") from None
    net.to(device).eval()
    return net, config


class _Turns:
    """Per game and faction: the paper's once-per-unit bookkeeping and the frame history."""

    def __init__(self, stack: int):
        from atlatl_marl.envs.stacking import FrameHistory

        self.phase = -1
        self.last_decided = -1
        self.history = FrameHistory(stack)


class DQNPolicy:
    """Greedy play of a trained network (Q-values, or logits for a PPO actor)."""

    name = "dqn"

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
            network, config = load_model(path, device)
        self.path = None if path is None else os.fspath(path)
        self.net, self.config = network, config
        self.device = device
        self.mask = bool(config["masked"]) if mask is None else bool(mask)
        self.paper_interface = config["interface"] == "paper"
        self.stack = int(config["frame_stack"])
        self._observe = obs_module.OBSERVATIONS[config["observation"]][0]
        self._turns: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def __repr__(self) -> str:
        return f"DQNPolicy({self.path!r})"

    def reset(self, seed=None) -> None:
        """Greedy play draws no random numbers; per-game bookkeeping is keyed by the state."""
        self._turns = weakref.WeakKeyDictionary()

    def _turns_for(self, state: GameState) -> _Turns:
        per_state = self._turns.get(state)
        if per_state is None:
            per_state = self._turns[state] = {}
        faction = state.faction_on_move
        if faction not in per_state:
            per_state[faction] = _Turns(self.stack)
        return per_state[faction]

    def act(self, state: GameState) -> int:
        return self.act_batch([state])[0]

    def act_batch(self, states: list[GameState]) -> list[int]:
        """Decisions for many states (each with a unit on move) through one forward pass."""
        import torch

        actions = [SKIP] * len(states)
        pending, frames = [], []
        for i, state in enumerate(states):
            if state.unit_on_move < 0:
                raise ValueError("the game is over: no unit is on move")
            turns = self._turns_for(state)
            if self.paper_interface:
                if turns.phase == state.phases_complete and state.unit_on_move <= turns.last_decided:
                    continue  # this unit had its turn this phase
                turns.phase, turns.last_decided = state.phases_complete, state.unit_on_move
            frame = np.asarray(self._observe(state, state.faction_on_move), dtype=np.float32)
            frames.append(turns.history.push(frame))
            pending.append(i)
        if not pending:
            return actions
        with torch.no_grad():
            scores = self.net(torch.from_numpy(np.stack(frames)).to(self.device)).cpu().numpy()
        for row, i in zip(scores, pending):
            legal = states[i].legal_action_mask().astype(bool)
            if self.mask:
                row = np.where(legal, row, -np.inf)
            best = int(np.argmax(row))
            actions[i] = best if legal[best] else SKIP
        return actions


def make_dqn_policy(argument: str, seed=None) -> DQNPolicy:
    """Factory for the registered name ``dqn:PATH`` (one torch thread: pit runs one per worker)."""
    return DQNPolicy(argument, seed=seed, threads=1)


__all__ = ["DQNPolicy", "ModelError", "load_model", "save_model", "build_network", "make_dqn_policy", "MODEL_FORMAT"]
