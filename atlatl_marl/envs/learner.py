"""The learner's side of one game, as kernels: the one home of the single-agent env's rules.

:class:`~atlatl_marl.envs.single_agent.SingleAgentEnv` calls these kernels on its one game from
Python, and the lockstep vector env (:mod:`atlatl_marl.envs.lockstep`) calls the same kernels on
each of its games inside one compiled loop, so both play, skip and reward alike by construction:

* :func:`learner_action`: the learner's decision about its unit on move (an illegal one leaves
  the unit, using up its turn);
* :func:`play_until_learner`: the opponent's decisions and the learner's automatic skips until
  the learner has a fresh decision; it stops early, handing the move back to the caller, when
  the opponent is a Python policy (:data:`EXTERNAL_OPPONENT`); a search opponent
  (:data:`SEARCH_OPPONENT`) decides through the room it is lent (``policies.search.OpponentRoom``);
* :func:`step_reward` and :func:`transition_reward`: the reward of one learner step.

The settings the kernels read are one :class:`LearnerRules` tuple.
"""

from __future__ import annotations

from typing import NamedTuple

from atlatl_marl.engine.compile import kernel
from atlatl_marl.engine.random_stream import as_stream
from atlatl_marl.engine.rules import (BLUE, CLOCK_FACTION, CLOCK_ON_MOVE, SKIP, apply_decision, faction_strength,
                                      legal_action_mask)
from policies.builtin import policy_decision
from policies.search import opponent_decision
from policies.turns import had_turn, mark_turn

#: The paper's terminal bonus, added on the game's final transition.
TERMINAL_BONUS = 25.0
#: The reward kinds (see :mod:`atlatl_marl.envs.single_agent`), coded by their index here.
REWARDS = ("paper", "atlatl", "raw")
REWARD_PAPER, REWARD_ATLATL, REWARD_RAW = range(len(REWARDS))
#: Generated scenarios in which the learner never gets a decision are redrawn at most this often.
MAX_RESET_DRAWS = 100
#: Bound for drawing per-episode seeds of the opponent.
SEED_BOUND = 2**63 - 1
#: The opponent code of a policy the kernels cannot call (any Python policy object): the caller
#: plays its decisions, each time :func:`play_until_learner` stops with the opponent on move.
EXTERNAL_OPPONENT = -1
#: The opponent code of a search (``flat-mc``, ``mcts``) played inside the kernels: its settings and work
#: arrays come as the ``search`` argument of :func:`play_until_learner`
#: (``policies.search.OpponentRoom``), which is None for every other opponent.
SEARCH_OPPONENT = -2


class LearnerRules(NamedTuple):
    """What the kernels read of a single-agent env's settings."""

    learner: int  # rules.BLUE or rules.RED
    paper_interface: bool  # the learner decides each unit once a phase
    opponent: int  # the opponent's fast_kind (policies.builtin), EXTERNAL_OPPONENT or SEARCH_OPPONENT
    reward: int  # REWARD_PAPER, REWARD_ATLATL or REWARD_RAW


@kernel(allocates=False)
def learner_action(action, static, dynamic, learner_memory, mask, scratch):
    """Apply the learner's ``action`` about its unit on move, or leave the unit (skip) when the
    action is illegal; the unit's turn is used either way. Returns whether it was illegal."""
    legal_action_mask(static, dynamic, mask, scratch)
    illegal = not (0 <= action < static.num_actions and mask[action] != 0)
    mark_turn(dynamic, learner_memory)
    apply_decision(SKIP if illegal else action, static, dynamic, scratch)
    return illegal


@kernel(allocates=False)
def play_until_learner(static, dynamic, rules, opp_stream, opp_memory, learner_memory, mask, scratch, search):
    """Play the opponent's decisions (``rules.opponent``'s kernel, or the search lent as
    ``search``, drawing from the generator whose state is ``opp_stream``) and the learner's
    automatic skips of units it has decided this phase (paper interface), until the learner has
    a fresh decision or the game is over (False), or until an external opponent is on move
    (True: the caller plays its decision and calls again).

    ``search`` is None unless the opponent is a search: numba then compiles this kernel without
    the search's code (it prunes the branch on a None argument), as it was before searches
    could be lent."""
    clock = dynamic.clock
    learner = rules.learner
    while clock[CLOCK_ON_MOVE] >= 0:
        if clock[CLOCK_FACTION] != learner:
            if rules.opponent == EXTERNAL_OPPONENT:
                return True
            if search is not None:
                action = opponent_decision(static, dynamic, as_stream(opp_stream), search, mask, scratch)
            else:
                action = policy_decision(rules.opponent, static, dynamic, as_stream(opp_stream), opp_memory, mask,
                                         scratch)
            apply_decision(action, static, dynamic, scratch)
        elif rules.paper_interface and had_turn(dynamic, learner_memory):
            apply_decision(SKIP, static, dynamic, scratch)
        else:
            return False
    return False


@kernel(allocates=False)
def transition_reward(delta, strength_now, strength_start, terminal, kind):
    """The reward of one transition from the learner's side: the score ``delta`` for
    ``REWARD_RAW``; else ``max(delta, 0)`` times the learner's strength ratio, plus the terminal
    bonus on the final step (scaled by the same ratio for ``REWARD_ATLATL``)."""
    if kind == REWARD_RAW:
        return delta
    ratio = strength_now / strength_start if strength_start > 0 else 0.0
    gain = (0.0 if 0.0 > delta else delta) * ratio
    if not terminal:
        return gain
    return gain + (TERMINAL_BONUS * ratio if kind == REWARD_ATLATL else TERMINAL_BONUS)


@kernel(allocates=False)
def step_reward(static, dynamic, rules, score_before, start_strength):
    """``(reward, score delta)`` of a learner step that began at blue's score ``score_before``."""
    sign = 1.0 if rules.learner == BLUE else -1.0
    delta = sign * (dynamic.score[0] - score_before)
    reward = transition_reward(delta, faction_strength(rules.learner, static, dynamic), start_strength,
                               dynamic.clock[CLOCK_ON_MOVE] < 0, rules.reward)
    return reward, delta


__all__ = ["EXTERNAL_OPPONENT", "SEARCH_OPPONENT", "LearnerRules", "MAX_RESET_DRAWS", "SEED_BOUND", "REWARDS", "TERMINAL_BONUS", "learner_action", "play_until_learner",
           "step_reward", "transition_reward"]
