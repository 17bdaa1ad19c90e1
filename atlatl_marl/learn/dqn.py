"""DQN and masked DQN: the paper's algorithm and its masked variant, as one module of the
algorithms' registry (:mod:`atlatl_marl.learn.algorithms`).

Its settings section is :class:`DQNSettings` (the replay buffer, the exploration schedule, the
TD target, the warm start from Pass-Agg's decisions); :func:`build` makes the SB3 model,
:func:`run` warm-starts it when asked (:mod:`atlatl_marl.learn.warm_start`) and runs SB3's
loop for the run's steps. ``dqn`` is SB3's own DQN with the paper's settings; ``masked-dqn``
is :class:`~atlatl_marl.learn.masked_dqn.MaskedDQN`. torch and SB3 are imported inside the
functions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from atlatl_marl.learn.algorithms import MAX_BATCH, MAX_STEPS, Algorithm, ReturnSettings, register_algorithm
from atlatl_marl.learn.warm_start import IMITATION_TARGETS
from atlatl_marl.settings import SettingError, setting

DQN, MASKED_DQN = "dqn", "masked-dqn"
#: Most transitions a replay buffer holds: 10M is already tens of GB for the global observation
#: at L = 12.
MAX_BUFFER = 10_000_000
#: The longest n-step window: gamma ** 20 is below a quarter at the paper's gamma.
MAX_N_STEP = 20
#: Demonstration games are drawn from this seed offset plus the run's seed.
DEMONSTRATION_SEED_OFFSET = 20_000
#: With --imitation-weight, each update's demonstration batch is the replay batch's size over this.
DEMONSTRATION_BATCH_SHARE = 4
#: Fewer gradient updates than this, and a run is warned that it will barely learn.
FEW_UPDATES = 1000


def run_buffer(buffer_size: int, steps: int) -> int:
    """The replay buffer a run of ``steps`` allocates and records: no larger than the run, since a
    larger one never fills, and at least one row."""
    return max(1, min(buffer_size, steps))


@dataclass(kw_only=True)
class DQNSettings:
    """DQN's settings: the replay buffer, exploration, the TD target, the warm start."""

    TITLE = "DQN (and the teacher's masked-DQN --steps)"

    buffer_size: int = setting("--buffer", preset=True, minimum=1, maximum=MAX_BUFFER, hyperparameter=True,
                               help="replay buffer size (capped at --steps)")
    learning_starts: int = setting("--learning-starts", preset=True, minimum=0, hyperparameter=True,
                                   help="random steps before the first update")
    n_step: int = setting("--n-step", sweep=True, default=1, metavar="N", minimum=1, maximum=MAX_N_STEP, hyperparameter=True,
                          help="DQN's TD target sums N rewards of the game before the target network's "
                               "value, discounted by gamma ** N (n-step returns; 1: the one-step target)")
    target_update_interval: int = setting("--target-update", default=1000, minimum=1, hyperparameter=True,
                                          help="steps between target network updates")
    exploration_initial_eps: float = setting("--initial-eps", sweep=True, default=1.0, minimum=0.0, maximum=1.0, hyperparameter=True,
                                             help="initial epsilon")
    exploration_fraction: float = setting("--exploration-fraction", preset=True, minimum=0.0, maximum=1.0, hyperparameter=True,
                                          help="share of the run over which epsilon decays")
    exploration_final_eps: float = setting("--final-eps", default=0.01, minimum=0.0, maximum=1.0, hyperparameter=True, help="final epsilon")
    demonstrations: int = setting("--demonstrations", sweep=True, default=0, minimum=0, maximum=MAX_BUFFER, hyperparameter=True,
                                  help="Pass-Agg decisions the DQN's Q-network first learns to imitate (0: none; "
                                       "see learn/warm_start.py)")
    imitation_updates: int = setting("--imitation-updates", default=2000, minimum=1, maximum=MAX_STEPS,
                                     hyperparameter=True, help="supervised minibatches of the warm start")
    imitation: str = setting("--imitation", sweep=True, default="ranking", choices=IMITATION_TARGETS, hyperparameter=True,
                             help="how the warm start fits the Q-network: rank Pass-Agg's action first, or fit "
                                  "its Q-value to the return that followed, with a margin over the others")
    imitation_weight: float = setting("--imitation-weight", sweep=True, default=0.0, minimum=0.0, maximum=1000.0,
                                      hyperparameter=True,
                                      help="keep the warm start's margin loss on Pass-Agg's decisions in every "
                                           "masked-DQN update, with this weight (DQfD's lambda; 0: off)")
    imitation_decay_steps: int = setting("--imitation-decay-steps", sweep=True, default=0, minimum=0, maximum=MAX_STEPS,
                                         hyperparameter=True,
                                         help="lower the kept loss's weight linearly to zero over this many "
                                              "steps (0: keep it fixed)")
    train_freq: int = setting("--train-freq", preset=True, minimum=1, hyperparameter=True,
                              help="env steps (of all games together) between updates")
    gradient_steps: int = setting("--gradient-steps", preset=True, minimum=1, maximum=MAX_BATCH, hyperparameter=True,
                                  help="gradient steps per update")

    @staticmethod
    def check_section(config) -> None:
        """SettingError for DQN settings that cannot work together."""
        if config.imitation_weight and (not config.demonstrations or config.algo != MASKED_DQN):
            raise SettingError(lambda n: f"{n('imitation_weight')} keeps a masked-DQN warm start's loss: it needs "
                                         f"{n('demonstrations')} and {n('algo', MASKED_DQN)}")
        if config.imitation_decay_steps and not config.imitation_weight:
            raise SettingError(lambda n: f"{n('imitation_decay_steps')} lowers the kept warm-start loss: it needs "
                                         f"{n('imitation_weight')}")
        config.buffer_size = run_buffer(config.buffer_size, config.steps)


def check(config) -> None:
    """A DQN run learns for its steps: it needs some."""
    if config.steps == 0:
        raise SettingError(lambda n: f"{n('steps', 0)} trains nothing without a {n('teacher')}")


def updates_planned(config) -> int:
    """About the gradient updates a run makes: none before ``learning_starts``, then
    ``gradient_steps`` every ``train_freq`` steps of all games (SB3 may make one more)."""
    per_update = config.train_freq * config.n_envs
    return max(0, config.steps - config.learning_starts) // per_update * config.gradient_steps


def preflight(config) -> str | None:
    """SettingError for a run that would make no gradient update at all; a one-line warning for
    one that makes very few (None when there is nothing to say)."""
    if config.steps == 0:
        return None
    updates = updates_planned(config)
    if updates == 0:
        raise SettingError(lambda n: f"{n('steps', config.steps)} leaves no gradient update: learning starts after "
                                     f"{n('learning_starts', config.learning_starts)} steps and updates come every "
                                     f"{config.train_freq * config.n_envs}")
    if updates < FEW_UPDATES:
        return f"warning: this run makes only {updates} gradient updates; the model will barely learn (raise steps)"
    return None


def build(config, env, device: str, tensorboard: str | None = None, masked: bool | None = None):
    """The SB3 DQN (``masked``: MaskedDQN; by default as ``config.algo`` says) on ``env``."""
    from stable_baselines3 import DQN as SB3DQN

    from atlatl_marl.learn.masked_dqn import MaskedDQN
    from atlatl_marl.learn.nets import NETS

    if masked is None:
        masked = config.algo == MASKED_DQN
    policy_kwargs = dict(features_extractor_class=NETS[config.net], normalize_images=False,
                         net_arch=list(config.net_arch))
    return (MaskedDQN if masked else SB3DQN)(
        "MlpPolicy", env, learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size, gamma=config.gamma,
        target_update_interval=config.target_update_interval, exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps, exploration_fraction=config.exploration_fraction,
        train_freq=config.train_freq, gradient_steps=config.gradient_steps, seed=config.seed,
        policy_kwargs=policy_kwargs, n_steps=config.n_step, tensorboard_log=tensorboard, device=device, verbose=0)


def warm_start_model(config, model) -> dict:
    """Fit the Q-network to Pass-Agg's decisions (:mod:`atlatl_marl.learn.warm_start`)."""
    from atlatl_marl.learn.warm_start import collect_demonstrations, imitate

    started = time.perf_counter()
    demos = collect_demonstrations(config, config.demonstrations, config.seed + DEMONSTRATION_SEED_OFFSET)
    agreement = imitate(model, *demos, updates=config.imitation_updates, seed=config.seed, target=config.imitation)
    keep_demonstrations(config, model, demos)
    return {"demonstrations": config.demonstrations, "updates": config.imitation_updates, "target": config.imitation,
            "agreement": round(agreement, 4), "seconds": round(time.perf_counter() - started, 2)}


def keep_demonstrations(config, model, demos=None) -> None:
    """With ``--imitation-weight``, hand the demonstrations to masked DQN's updates (collected
    again, the same ones, when a run resumes)."""
    from atlatl_marl.learn.warm_start import collect_demonstrations, margin

    if not config.imitation_weight:
        return
    if demos is None:
        demos = collect_demonstrations(config, config.demonstrations, config.seed + DEMONSTRATION_SEED_OFFSET)
    observations, actions, masks, returns = demos
    model.keep_demonstrations(observations, actions, masks, weight=config.imitation_weight, margin=margin(returns),
                              batch_size=max(1, config.batch_size // DEMONSTRATION_BATCH_SHARE),
                              decay_steps=config.imitation_decay_steps)


def run(run) -> dict:
    """Warm-start (a fresh run with ``demonstrations``), then DQN's own steps."""
    from atlatl_marl.learn.run_loop import learn_steps

    config, model = run.config, run.model
    warm_start = None
    if run.latest is None and config.demonstrations:
        warm_start = warm_start_model(config, model)
    elif run.latest is not None:
        keep_demonstrations(config, model)
    learn_steps(run, config.algo.upper().replace("-", "_"))
    return {"warm_start": warm_start}


def describe(config) -> str:
    return f"{config.algo} {config.steps:,} steps"


for _name, _masked, _help in ((DQN, False, "the paper's DQN (SB3's), unmasked"),
                              (MASKED_DQN, True, "DQN masking greedy, exploration and target")):
    register_algorithm(Algorithm(_name, _help, build=build, run=run, settings=DQNSettings,
                                 sections=lambda config: (ReturnSettings, DQNSettings), check=check, preflight=preflight,
                                 describe=describe, masked=_masked,
                                 extra={"updates_planned": updates_planned}))


__all__ = ["DEMONSTRATION_SEED_OFFSET", "DQN", "DQNSettings", "MASKED_DQN", "build", "keep_demonstrations",
           "preflight", "run", "run_buffer", "updates_planned", "warm_start_model"]
