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

:func:`guided_search` builds the search over a network in memory (expert iteration's workers);
the ``az`` spec's factory, ``az:model=PATH`` for a model file or a committed model's name, is
:func:`atlatl_marl.learn.model_policy.make_az_policy`.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from atlatl_marl.engine.rules import BLUE

#: Leaves whose observations are built and scored in one forward pass at most.
MAX_FORWARD_BATCH = 4096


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
        head = config.get("value_head")  # {"hidden": [...], "scale": x}, or None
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


def guided_options(text: str, label: str = "az") -> dict:
    """The ``az`` options in ``text`` (every one but ``model``), with their defaults and ``mix``
    filled in; ValueError in one line."""
    from policies.registry import AZ_OPTIONS, parse_options
    from policies.search.guided import leaf_mix

    declared = tuple(o for o in AZ_OPTIONS if o.name != "model")
    values, _ = parse_options(label, declared, text)
    try:
        values["mix"] = leaf_mix(values["mix"], values["rollouts"])
    except ValueError as e:
        raise ValueError(f"{label}: {e}") from None
    return values


def guided_search(net, config: dict, options: dict, seed=None, name: str | None = None):
    """:class:`policies.search.guided.GuidedSearch` over ``net`` (a network and its model-file
    ``config``) with the ``az`` options ``options`` (``guided_options``'s, or the spec's)."""
    from policies.search.guided import GuidedSearch

    options = dict(options)
    evaluator = NetworkEvaluator(net, config, options.pop("temperature"))
    return GuidedSearch(evaluator, seed=seed, name=name, **options)


__all__ = ["NetworkEvaluator", "guided_options", "guided_search"]
