"""Trained-model files: what they hold, writing them, and loading them without running code.

A model file is ``torch.save`` of a plain dict: ``{"format", "format_version", "config",
"state_dict"}``, where ``config`` holds only strings, numbers and lists and ``state_dict`` only
tensors. :func:`load_model` reads it with ``torch.load(weights_only=True)``, which refuses any
pickled object other than tensors and plain containers, so loading a model file does not run
code from it. What loading trusts: that the file's numbers are the network you want to play;
the config is validated (known network and observation names, bounded shapes) before anything
is built. A JSON of how the model was trained sits beside it for people; loading does not read
it. (Training checkpoints, by contrast, are for resuming your own runs.)
"""

from __future__ import annotations

import os

import numpy as np

from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import atomic_write

MODEL_FORMAT = "atlatl-marl-model"
MODEL_FORMAT_VERSION = 1
#: Largest board side and channel count a model file may ask for (guards hostile files).
MAX_MODEL_SIDE = 256
MAX_MODEL_CHANNELS = 4096
MAX_ACTIONS = 19
CONFIG_KEYS = ("algo", "observation", "obs_shape", "frame_stack", "n_actions", "net", "net_arch",
               "activation", "extractor_kwargs", "masked", "interface")


class ModelError(AtlatlError, ValueError):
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
    atomic_write(path, lambda f: torch.save(payload, f))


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


__all__ = ["MODEL_FORMAT", "ModelError", "build_network", "load_model", "save_model"]
