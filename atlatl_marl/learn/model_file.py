"""Trained-model files: what they hold, writing them, and loading them without running code.

A model file is ``torch.save`` of a plain dict: ``{"format", "format_version", "config",
"state_dict"}``, where ``config`` holds only strings, numbers and lists and ``state_dict`` only
tensors. :func:`load_model` reads it with ``torch.load(weights_only=True)``, which refuses any
pickled object other than tensors and plain containers, so loading a model file does not run
code from it. What loading trusts: that the file's numbers are the network you want to play;
the config is validated (known network and observation names, every size bounded) before
anything is built, and the network it describes is first built on torch's ``meta`` device (no
memory) and compared, tensor by tensor, with the file's weights: a config that asks for more than
the file holds is refused before a byte is allocated for it. Weights must be finite. A JSON of how the model was trained sits beside it for people; loading does not read
it. (Training checkpoints, by contrast, are for resuming your own runs.)
"""

from __future__ import annotations

import io
import os

import numpy as np

from atlatl_marl.engine.hexgrid import MAX_MAP_SIDE
from atlatl_marl.engine.rules import NUM_ACTIONS_RING1, NUM_ACTIONS_RING2
from atlatl_marl.errors import AtlatlError
from atlatl_marl.files import atomic_write, check_zip, display_name, read_bytes, shown
from atlatl_marl.learn.algorithms import ALGORITHMS

#: Frames a run may stack: the paper stacks none; a model file may hold no more.
MAX_FRAME_STACK = 32
MODEL_FORMAT = "atlatl-marl-model"
MODEL_FORMAT_VERSION = 1
# Bounds of what a model file may ask for (hostile files), each checked before anything is built.
#: Largest model file read: the paper's network on the largest board (32 x 32) is about 140 MB.
MAX_MODEL_BYTES = 512 * 1024 * 1024
#: Largest board side of an observation: the engine's largest map.
MAX_MODEL_SIDE = MAX_MAP_SIDE
#: Most observation channels: the global view's 18 planes stacked MAX_FRAME_STACK times is 576.
MAX_MODEL_CHANNELS = 1024
#: Widest layer (features_dim, net_arch entries): the paper's is 512 features.
MAX_LAYER_WIDTH = 4096
#: Most hex-conv channels: the paper's 64.
MAX_CONV_CHANNELS = 1024
#: Most residual hex-conv layers: the paper's 7.
MAX_RESIDUAL_LAYERS = 64
#: Most hidden layers of the head (net_arch): SB3's default has 2.
MAX_HEAD_LAYERS = 16
#: The action counts a game has (ring 1, or rings 1 and 2).
ACTION_COUNTS = (NUM_ACTIONS_RING1, NUM_ACTIONS_RING2)
MAX_ACTIONS = NUM_ACTIONS_RING2
CONFIG_KEYS = ("algo", "observation", "obs_shape", "frame_stack", "n_actions", "net", "net_arch",
               "activation", "extractor_kwargs", "masked", "interface")
#: Keys a config may hold besides those: ``value_head``, ``{"hidden": [widths], "scale": x}``, the
#: policy-value network's value head (see :class:`~atlatl_marl.learn.nets.ActionValueNet`).
OPTIONAL_CONFIG_KEYS = ("value_head",)
#: Largest value scale a file may give (a score unit: the largest board's score range is far less).
MAX_VALUE_SCALE = 1e9


class ModelError(AtlatlError, ValueError):
    """A model file that cannot be played; the message is one line."""


def save_model(path: str | os.PathLike, state_dict: dict, config: dict) -> None:
    """Write a model file (atomically: a kill mid-write leaves the old file)."""
    import torch

    missing = [k for k in CONFIG_KEYS if k not in config]
    if missing:
        raise ValueError(f"model config lacks {missing}")
    payload = {"format": MODEL_FORMAT, "format_version": MODEL_FORMAT_VERSION,
               "config": {k: config[k] for k in CONFIG_KEYS + OPTIONAL_CONFIG_KEYS if k in config},
               "state_dict": {k: v.detach().cpu() for k, v in state_dict.items()}}
    atomic_write(path, lambda f: torch.save(payload, f))


def _bounded_int(value, low: int, high: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high


def _check_config(config, where: str) -> dict:
    """The config, once every field has its type and every size its bound; else one line."""
    from atlatl_marl import observations as obs_module
    from atlatl_marl.learn.nets import NETS

    if not isinstance(config, dict) or any(k not in config for k in CONFIG_KEYS):
        raise ModelError(f"{where}: the model config lacks some of {list(CONFIG_KEYS)}")
    shape = config["obs_shape"]
    if (not isinstance(shape, list) or len(shape) != 3 or not _bounded_int(shape[0], 1, MAX_MODEL_CHANNELS)
            or not all(_bounded_int(s, 1, MAX_MODEL_SIDE) for s in shape[1:])):
        raise ModelError(f"{where}: bad obs_shape {shown(shape)} (channels 1..{MAX_MODEL_CHANNELS}, "
                         f"sides 1..{MAX_MODEL_SIDE})")
    for key in ("algo", "net", "observation", "activation", "interface"):
        if not isinstance(config[key], str):
            raise ModelError(f"{where}: {key} must be a string, got {shown(config[key])}")
    if config["net"] not in NETS:
        raise ModelError(f"{where}: unknown net {shown(config['net'])}")
    if config["observation"] not in obs_module.OBSERVATIONS:
        raise ModelError(f"{where}: this install has no observation {shown(config['observation'])} "
                         f"(it has {sorted(obs_module.OBSERVATIONS)})")
    if not (_bounded_int(config["n_actions"], 0, MAX_ACTIONS) and config["n_actions"] in ACTION_COUNTS):
        raise ModelError(f"{where}: bad n_actions {shown(config['n_actions'])} (a game has 7 or 19 actions)")
    if not (_bounded_int(config["frame_stack"], 1, MAX_FRAME_STACK) and shape[0] % config["frame_stack"] == 0):
        raise ModelError(f"{where}: bad frame_stack {shown(config['frame_stack'])} (1..{MAX_FRAME_STACK}, "
                         f"dividing the {shape[0]} channels)")
    arch = config["net_arch"]
    if (not isinstance(arch, list) or len(arch) > MAX_HEAD_LAYERS
            or not all(_bounded_int(a, 1, MAX_LAYER_WIDTH) for a in arch)):
        raise ModelError(f"{where}: bad net_arch {shown(arch)} (at most {MAX_HEAD_LAYERS} layers "
                         f"of 1..{MAX_LAYER_WIDTH})")
    if config["activation"] not in ("relu", "tanh") or config["interface"] not in ("paper", "free"):
        raise ModelError(f"{where}: bad activation or interface")
    if not isinstance(config["masked"], bool):
        raise ModelError(f"{where}: masked must be true or false, got {shown(config['masked'])}")
    kwargs = config["extractor_kwargs"]
    bounds = {"features_dim": (1, MAX_LAYER_WIDTH), "channels": (1, MAX_CONV_CHANNELS),
              "layers": (0, MAX_RESIDUAL_LAYERS), "column_parity": (0, 1)}
    if not isinstance(kwargs, dict) or not set(kwargs) <= set(bounds):
        raise ModelError(f"{where}: bad extractor_kwargs {shown(kwargs)} (known: {', '.join(bounds)})")
    for key, value in kwargs.items():
        if not _bounded_int(value, *bounds[key]):
            raise ModelError(f"{where}: bad extractor_kwargs.{key} {shown(value)} (an integer in "
                             f"{bounds[key][0]}..{bounds[key][1]})")
    extra = sorted(set(config) - set(CONFIG_KEYS) - set(OPTIONAL_CONFIG_KEYS))
    if extra:
        raise ModelError(f"{where}: unknown model config key {shown(extra[0])}")
    head = config.get("value_head")
    if head is not None:
        hidden, scale = (head.get("hidden"), head.get("scale")) if isinstance(head, dict) else (None, None)
        if (not isinstance(head, dict) or set(head) != {"hidden", "scale"} or not isinstance(hidden, list)
                or len(hidden) > MAX_HEAD_LAYERS or not all(_bounded_int(a, 1, MAX_LAYER_WIDTH) for a in hidden)
                or isinstance(scale, bool) or not isinstance(scale, (int, float))
                or not 0 < scale <= MAX_VALUE_SCALE):
            raise ModelError(f"{where}: bad value_head {shown(head)} (hidden: at most {MAX_HEAD_LAYERS} layers of "
                             f"1..{MAX_LAYER_WIDTH}; scale: a number in (0, {MAX_VALUE_SCALE:g}])")
    return config


def _check_weights(state_dict, config: dict, where: str) -> None:
    """Refuse weights that are not a dict of finite tensors shaped as the config's network.

    The network is built on the ``meta`` device, which allocates nothing, so a config asking
    for terabytes costs nothing here; once every shape matches, the real network is no larger
    than the file."""
    import torch

    if not isinstance(state_dict, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                                   for k, v in state_dict.items()):
        raise ModelError(f"{where}: the weights are not a dict of named tensors")
    with torch.device("meta"):
        expected = {k: tuple(v.shape) for k, v in build_network(config).state_dict().items()}
    got = {k: tuple(v.shape) for k, v in state_dict.items()}
    if got != expected:
        missing = sorted(set(expected) - set(got))
        extra = sorted(set(got) - set(expected))
        wrong = sorted(k for k in set(got) & set(expected) if got[k] != expected[k])
        detail = (f"missing {shown(missing[0])}" if missing else f"unexpected {shown(extra[0])}" if extra
                  else f"{shown(wrong[0])} is {got[wrong[0]]}, the config's network has {expected[wrong[0]]}")
        raise ModelError(f"{where}: weights do not fit the network its config describes ({detail})")
    for key, tensor in state_dict.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise ModelError(f"{where}: weight {shown(key)} holds NaN or infinity")


def build_network(config: dict):
    """The inference network (:class:`~atlatl_marl.nets.ActionValueNet`) a config describes."""
    from gymnasium import spaces

    from atlatl_marl.learn.nets import ActionValueNet

    space = spaces.Box(-np.inf, np.inf, shape=tuple(config["obs_shape"]), dtype=np.float32)
    head = config.get("value_head")
    return ActionValueNet(space, config["net"], config["n_actions"], config["net_arch"],
                          config["activation"], config["extractor_kwargs"],
                          value_hidden=None if head is None else head["hidden"])


def load_model(path: str | os.PathLike, device: str = "cpu"):
    """``(network, config)`` from a model file, loading weights only (see the module docstring)."""
    import torch

    where = display_name(path)
    if not os.path.exists(path):
        raise ModelError(f"{where}: no such model file")
    raw = read_bytes(path, MAX_MODEL_BYTES, ModelError)  # a regular file, size capped while read
    check_zip(raw, where, MAX_MODEL_BYTES, ModelError)  # what it inflates to, before any inflating
    try:
        payload = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # an unpickling refusal or a corrupt file
        raise ModelError(f"{where}: not a loadable weights-only model file ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != MODEL_FORMAT:
        raise ModelError(f"{where}: not an {MODEL_FORMAT} file")
    if payload.get("format_version") != MODEL_FORMAT_VERSION:
        raise ModelError(f"{where}: format version {shown(payload.get('format_version'))} is not {MODEL_FORMAT_VERSION}")
    config = _check_config(payload.get("config"), where)
    _check_weights(payload.get("state_dict"), config, where)
    net = build_network(config)
    try:
        net.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError, TypeError) as exc:
        raise ModelError(f"{where}: weights do not fit the network ({str(exc).splitlines()[0]})") from None
    net.to(device).eval()
    _probe(net, config, where, device)
    return net, config


#: Observations of the probe batch a loaded network must answer with finite values.
PROBE_BATCH = 4


def _probe(net, config: dict, where: str, device: str) -> None:
    """ModelError unless the network's outputs are finite on a probe batch (all zeros, all ones,
    and random 0/1 planes like an observation's): finite weights can still overflow (all weights
    x1e37 gave NaN Q-values, argmax picked skip, and pit printed a normal-looking score)."""
    import torch

    shape = tuple(config["obs_shape"])
    generator = torch.Generator().manual_seed(0)
    batch = torch.stack([torch.zeros(shape), torch.ones(shape),
                         *(torch.randint(0, 2, shape, generator=generator).float() for _ in range(PROBE_BATCH - 2))])
    with torch.no_grad():
        out = net(batch.to(device))
        if getattr(net, "v_net", None) is not None:
            out = torch.cat([out, net.policy_value(batch.to(device))[1][:, None]], dim=1)
    if not bool(torch.isfinite(out).all()):
        raise ModelError(f"{where}: the network gives non-finite Q-values (NaN or infinity) on a probe batch: "
                         "its weights overflow")


# --- export from a training run --------------------------------------------------------------

def model_config(config, model) -> dict:
    """The config a model file stores for a training run's SB3 ``model`` (see the module
    docstring); the activation and the masking are what the run's algorithm says of its network."""
    shape = [int(s) for s in model.observation_space.shape]
    algorithm = ALGORITHMS[config.algo]
    out = {"algo": config.algo, "observation": config.obs, "obs_shape": shape,
           "frame_stack": int(config.frame_stack), "n_actions": int(model.action_space.n),
           "net": config.net, "net_arch": [int(a) for a in config.net_arch],
           "activation": algorithm.activation, "extractor_kwargs": {}, "masked": algorithm.masked,
           "interface": config.interface}
    q_net = getattr(model, "q_net", None)
    if getattr(q_net, "v_net", None) is not None:  # a policy-value network (expert iteration's)
        scale = getattr(q_net, "value_scale", None)
        out["value_head"] = {"hidden": [int(a) for a in q_net.value_hidden], "scale": 1.0 if scale is None else float(scale)}
    return out


def inference_state_dict(model) -> dict:
    """The weights of the acting network under :class:`~atlatl_marl.nets.ActionValueNet`'s keys."""
    if hasattr(model, "q_net"):  # DQN: SB3's QNetwork has those keys already
        return dict(model.q_net.state_dict())
    policy = model.policy  # MaskablePPO: shared extractor, the actor's MLP, then the action head
    state = {f"features_extractor.{k}": v for k, v in policy.features_extractor.state_dict().items()}
    policy_net = policy.mlp_extractor.policy_net
    state.update({f"q_net.{k}": v for k, v in policy_net.state_dict().items()})
    head = len(policy_net)
    state.update({f"q_net.{head}.{k}": v for k, v in policy.action_net.state_dict().items()})
    return state


def exported_network(config, model):
    """``(network, config)``: a copy of the training run's acting network, as a model file would
    give it back (:func:`build_network` with the model's current weights, in eval mode)."""
    cfg = model_config(config, model)
    net = build_network(cfg)
    net.load_state_dict(inference_state_dict(model))
    net.to(model.device).eval()
    return net, cfg


def export_model(path: str | os.PathLike, config, model) -> None:
    """Write the training run's SB3 ``model`` as a model file."""
    save_model(path, inference_state_dict(model), model_config(config, model))


__all__ = ["MODEL_FORMAT", "ModelError", "build_network", "export_model", "exported_network", "inference_state_dict",
           "load_model", "model_config", "save_model"]
