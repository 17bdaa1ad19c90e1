"""A trained network as the search's evaluator, and the ``az`` policy built on it.

:class:`NetworkEvaluator` is the Python evaluator of :mod:`policies.search.evaluators`: for a
batch of leaves it builds each leaf's observation (the faction on move's, as the model was
trained to see it), runs one forward pass for all of them, and gives

* **priors**: the softmax of the network's outputs over the leaf's legal actions, at
  ``temperature`` (a student fitted by the teacher's soft loss has outputs that are logits of
  the teacher's preferences; a DQN's Q-values work too, less well);
* **values**: with a value head, blue's score so far plus the head's estimate of what the rest
  of the game adds, from the side on move, times the file's ``value_scale``; NaN without one
  (the search then needs play-outs, ``rollouts=``).

:func:`make_az_policy` is the factory of the ``az`` spec: ``az:model=PATH`` (a model file or a
committed model's name, ``best-L5``).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from atlatl_marl.engine.rules import BLUE

#: Leaves whose observations are built and scored in one forward pass at most.
MAX_FORWARD_BATCH = 4096


def value_head_of(config: dict) -> dict | None:
    """The model config's value head (``{"hidden": [...], "scale": x}``), None without one."""
    return config.get("value_head")


class NetworkEvaluator:
    """A model's network as a search evaluator (see the module's docstring)."""

    gives_priors = True

    def __init__(self, net, config: dict, temperature: float = 1.0, device: str = "cpu"):
        from atlatl_marl import observations as obs_module

        if config.get("frame_stack", 1) != 1:
            raise ValueError("the az search reads one frame a position: it needs a model trained with frame_stack 1")
        if not (isinstance(temperature, (int, float)) and 0 < temperature < math.inf):
            raise ValueError(f"temperature must be a number > 0, got {temperature!r}")
        self.net, self.config, self.device = net, config, device
        self.temperature = float(temperature)
        self._observe = obs_module.OBSERVATIONS[config["observation"]][0]
        head = value_head_of(config)
        self.value_scale = None if head is None else float(head["scale"])
        self.forward_passes = 0

    def evaluate(self, leaves: Sequence) -> tuple[np.ndarray, list[np.ndarray]]:
        import torch

        values = np.full(len(leaves), np.nan)
        priors: list[np.ndarray] = []
        frames = np.stack([np.asarray(self._observe(leaf.state, leaf.state.faction_on_move), np.float32)
                           for leaf in leaves])
        with torch.no_grad():
            outputs, estimates = [], []
            for start in range(0, len(frames), MAX_FORWARD_BATCH):
                x = torch.from_numpy(frames[start:start + MAX_FORWARD_BATCH]).to(self.device)
                if self.value_scale is not None:
                    q, v = self.net.policy_value(x)
                    estimates.append(v.cpu().numpy())
                else:
                    q = self.net(x)
                outputs.append(q.cpu().numpy())
                self.forward_passes += 1
        logits = np.concatenate(outputs).astype(np.float64)
        if not np.isfinite(logits).all():
            raise ValueError("the network gives non-finite outputs (NaN or infinity) on a leaf; it cannot guide a search")
        for row, leaf in zip(logits, leaves):
            chosen = row[leaf.codes] / self.temperature
            chosen = np.exp(chosen - chosen.max())
            priors.append(chosen / chosen.sum())
        if estimates:
            rest = np.concatenate(estimates).astype(np.float64) * self.value_scale
            for i, leaf in enumerate(leaves):
                side = 1.0 if leaf.state.faction_on_move == BLUE else -1.0
                values[i] = leaf.state.score + side * rest[i]
        return values, priors


def make_az_policy(seed=None, model: str | None = None, sims: int = 32, rollouts: int = 0, mix: float | None = None,
                   c: float = 1.25, temperature: float = 1.0, rollout: str = "pass-agg"):
    """The ``az`` spec's policy: :class:`policies.search.guided.GuidedSearch` over a model's
    :class:`NetworkEvaluator`; the model is loaded once a process (``model_policy``)."""
    import torch

    from atlatl_marl.learn.model_file import ModelError
    from atlatl_marl.learn.model_policy import _loaded
    from atlatl_marl.learn.zoo import resolve_model_name
    from policies.search.guided import GuidedSearch

    if not model:
        raise ValueError("az needs a model: az:model=PATH (a model file, or a committed model's name such as best-L5)")
    torch.set_num_threads(1)
    net, config = _loaded(resolve_model_name(model), "cpu")
    evaluator = NetworkEvaluator(net, config, temperature)
    if evaluator.value_scale is None and not rollouts:
        raise ModelError(f"az: {model} has no value head: give the search play-outs, rollouts=N (N >= 1)")
    shown = [f"model={model}", f"sims={sims}", f"rollouts={rollouts}"]
    shown += [] if mix is None else [f"mix={mix:g}"]
    shown += [] if c == 1.25 else [f"c={c:g}"]
    shown += [] if temperature == 1.0 else [f"temperature={temperature:g}"]
    shown += [] if rollout == "pass-agg" else [f"rollout={rollout}"]
    return GuidedSearch(evaluator, sims=sims, rollouts=rollouts, mix=mix, c=c, rollout=rollout, seed=seed,
                        name="az:" + ",".join(shown))


__all__ = ["NetworkEvaluator", "make_az_policy", "value_head_of"]
