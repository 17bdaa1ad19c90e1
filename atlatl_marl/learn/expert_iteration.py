"""Expert iteration (Anthony, Tian and Barber 2017): the network guides a search, the search labels
the positions the network plays into, the next network is fitted to those labels, and so on.

As an algorithm of the registry this module is ``expert-iteration``. Its rounds are the
teacher's (:mod:`atlatl_marl.learn.teacher`: collect, label, fit, with the same labels, pool,
loss, averaging, workers, checkpoints and ``--max-minutes``), with one difference: once the
network has been fitted, the teacher is the network's own guided search
(:class:`policies.search.guided.GuidedSearch` over :class:`~atlatl_marl.learn.network_evaluator.NetworkEvaluator`,
the ``az`` spec's options in ``--guided-search``), built in each collection worker from the
weights the round plays. Rounds 1 and 2 learn from ``--teacher`` (the search preset's flat
Monte Carlo), since an untrained network guides nothing and round 2 is collected while round 1
fits; the network of round ``r - 2`` guides round ``r``'s search from round 3 on.

The labels of a guided round are the search's completed values (a visited action's mean, an
unvisited one the root's mean) and its decision; the ``soft`` loss fits the softmax of those
values, so the network moves towards the search's improved policy (Gumbel MuZero's target,
with the root's mean for its mixed value).

The network is a policy-value one: a value head beside the policy head, on the same features
(:func:`build`), fitted by mean squared error onto each label's value target
(:meth:`~atlatl_marl.learn.teacher.Labels.value_targets`, ``--value-target``: by default the
teacher's value of its best action less the score so far, both from the side on move, so the
head estimates what the rest of the game adds; or the game's final score as collection played
it, the outcome, less the score so far; or the mean of the two), in units of the first fit's
spread of those targets (``value_scale`` in the model file). The guided search values its leaves by play-outs (``rollouts=``), by the head
(``rollouts=0``), or by ``mix`` of the two.
"""

from __future__ import annotations

from dataclasses import dataclass

from atlatl_marl.learn import teacher
from atlatl_marl.learn.network_evaluator import guided_options
from atlatl_marl.learn.algorithms import Algorithm, register_algorithm
from atlatl_marl.settings import SettingError, setting

EXPERT_ITERATION = "expert-iteration"
SELF_GUIDED = teacher.SELF_GUIDED
DEFAULT_GUIDED_SEARCH = "sims=16,rollouts=4,c=0.6"
FIRST_GUIDED_ROUND = teacher.FIRST_GUIDED_ROUND


#: The value head's hidden layers (on the extractor's features, beside the policy's head).
VALUE_HIDDEN = (64,)


@dataclass(kw_only=True)
class ExpertIterationSettings:
    """How the network's own search labels the rounds after its first fit."""

    TITLE = "expert iteration (the network's own search teaches)"

    value_weight: float = setting("--value-weight", default=1.0, minimum=0.0, maximum=1000.0,
                                  hyperparameter=True,
                                  help="the value head's share of the loss (mean squared error onto "
                                       "--value-target's target, in units of the first round's spread); "
                                       "0: the head is not fitted")

    value_target: str = setting("--value-target", preset=True, choices=teacher.VALUE_TARGETS,
                                hyperparameter=True,
                                help="what the value head is fitted onto, less the score so far: search, the "
                                     "teacher's value of its best action; outcome, the final score of the game "
                                     "as collection played it (labels of games still going when their chunk "
                                     "ended have none); mean, the mean of the two")

    guided_search: str = setting("--guided-search", preset=True, metavar="OPTIONS",
                                 hyperparameter=True,
                                 help="the az search the network guides from round 3 on: its options, "
                                      "as in az:... without model= (sims=N,rollouts=R,c=C,temperature=T,"
                                      "opponent=search|pass-agg,...); the search preset's is "
                                      f"{DEFAULT_GUIDED_SEARCH}, at L = 4 and 5 with opponent=pass-agg (red played "
                                      "as Pass-Agg inside the tree)")

    guided_from_round: int = setting("--guided-from-round", default=FIRST_GUIDED_ROUND, metavar="ROUND",
                                     minimum=FIRST_GUIDED_ROUND, maximum=teacher.MAX_TEACHER_ROUNDS + 1,
                                     hyperparameter=True,
                                     help="the first round the network's own search labels (the earlier ones "
                                          "learn from --teacher); past --teacher-rounds: none does, and the run "
                                          "is the teacher's rounds with the value head fitted")

    @staticmethod
    def check_section(config) -> None:
        if config.algo != EXPERT_ITERATION:
            return
        try:
            options = guided_options(config.guided_search, "--guided-search")
        except ValueError as e:
            reason = str(e)
            raise SettingError(lambda n: reason) from None
        if options["mix"] < 1.0 and config.value_weight == 0:
            raise SettingError(lambda n: f"{n('guided_search', config.guided_search)} values the leaves by the value "
                                         f"head, which {n('value_weight', 0)} does not fit")


def build(config, env, device: str, tensorboard: str | None = None):
    """The teacher's network with a value head beside its policy head, on the same features
    (in the acting network and its target copy, so checkpoints hold it and the average covers it)."""
    from atlatl_marl.learn.nets import mlp

    model = teacher.build(config, env, device, tensorboard)
    for net in (model.q_net, model.q_net_target):
        net.v_net = mlp(net.features_dim, list(VALUE_HIDDEN), 1).to(model.device)
        net.value_hidden = list(VALUE_HIDDEN)
        net.value_weight = float(config.value_weight)
        net.value_target = config.value_target
        net.value_scale = None
    return model


def sections(config) -> tuple:
    return (teacher.TeacherSettings, ExpertIterationSettings)


def run(run) -> dict:
    config = run.config
    summary = teacher.learn_from_teacher(run, guided=SELF_GUIDED + config.guided_search,
                                         guided_from_round=config.guided_from_round)
    guided = config.guided_search if guides(config) else None
    return {"teacher": {**summary, "guided_search": guided, "guided_from_round": config.guided_from_round,
                        "value_weight": config.value_weight, "value_target": config.value_target}}


def guides(config) -> bool:
    """Whether any of the run's rounds is labelled by the network's own search."""
    return config.guided_from_round <= config.teacher_rounds


def describe(config) -> str:
    taught = teacher.describe(config)[len('teacher '):]
    if not guides(config):
        return f"{EXPERT_ITERATION}: every round from {taught}, with the value head fitted (no round is guided)"
    last_taught = config.guided_from_round - 1
    return f"{EXPERT_ITERATION}: rounds 1-{last_taught} from {taught}, then the network's own az search " \
           f"({config.guided_search})"


def summary(meta: dict) -> list:
    lines = teacher.summary(meta)
    guided = (meta.get("teacher") or {}).get("guided_search")
    out = []
    for line in lines:
        line = line.replace(f"trained {teacher.TEACHER_ALGORITHM} ", f"trained {EXPERT_ITERATION} ", 1)
        if guided:
            line = line.replace(", learning from ", f", its own az search ({guided}) after learning from ", 1)
        out.append(line)
    return out


def check(config) -> None:
    if config.steps:
        raise SettingError(lambda n: f"{n('algo', EXPERT_ITERATION)} learns in rounds only: give {n('steps', 0)}")
    teacher.check(config)


teacher.ALGORITHMS_WITH_A_TEACHER.add(EXPERT_ITERATION)
register_algorithm(Algorithm(EXPERT_ITERATION, "expert iteration: the network's own guided search labels the rounds "
                             "after the first (which learns from --teacher)", build=build, run=run,
                             settings=ExpertIterationSettings, sections=sections, check=check, describe=describe,
                             summary=summary, masked=True, in_sweeps=False))


__all__ = ["DEFAULT_GUIDED_SEARCH", "EXPERT_ITERATION", "FIRST_GUIDED_ROUND", "ExpertIterationSettings", "SELF_GUIDED", "VALUE_HIDDEN"]
