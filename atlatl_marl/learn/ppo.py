"""MaskablePPO (sb3-contrib's), as one module of the algorithms' registry
(:mod:`atlatl_marl.learn.algorithms`): its settings section (:class:`PPOSettings`, the rollout
length; the rest are sb3-contrib's defaults), :func:`build` and :func:`run`. Its actor is
exported as the model file's network, with tanh activations. sb3-contrib is imported inside
the functions.
"""

from __future__ import annotations

from dataclasses import dataclass

from atlatl_marl.learn.algorithms import MAX_STEPS, Algorithm, ReturnSettings, register_algorithm
from atlatl_marl.settings import SettingError, setting

MASKABLE_PPO = "maskable-ppo"
#: MaskablePPO's passes over each rollout (sb3-contrib's default, which training keeps).
PPO_EPOCHS = 10


@dataclass(kw_only=True)
class PPOSettings:
    """MaskablePPO's settings."""

    TITLE = "MaskablePPO"

    ppo_n_steps: int = setting("--ppo-n-steps", preset=True, minimum=1, maximum=MAX_STEPS, hyperparameter=True,
                               help="MaskablePPO's rollout length per env")

    @staticmethod
    def check_section(config) -> None:
        """SettingError for DQN's settings given to MaskablePPO, which has no use for them."""
        if config.algo != MASKABLE_PPO:
            return
        if config.n_step > 1:
            raise SettingError(lambda n: f"{n('n_step')} sets DQN's TD target: use {n('algo', 'masked-dqn')} or dqn")
        if config.demonstrations:
            raise SettingError(lambda n: f"{n('demonstrations')} warm-starts DQN's Q-network: use "
                                         f"{n('algo', 'masked-dqn')} or dqn")


def check(config) -> None:
    """A MaskablePPO run learns for its steps: it needs some."""
    if config.steps == 0:
        raise SettingError(lambda n: f"{n('steps', 0)} trains nothing without a {n('teacher')}")


def updates_planned(config) -> int:
    """Each rollout: PPO_EPOCHS passes over it in minibatches."""
    rollout = config.ppo_n_steps * config.n_envs
    return config.steps // rollout * PPO_EPOCHS * -(-rollout // config.batch_size)


def preflight(config) -> str | None:
    """SettingError for a run shorter than one rollout."""
    if updates_planned(config) == 0:
        raise SettingError(lambda n: f"{n('steps', config.steps)} is less than one rollout "
                                     f"({n('ppo_n_steps', config.ppo_n_steps)} steps x "
                                     f"{n('n_envs', config.n_envs)} envs): MaskablePPO would never update")
    return None


def build(config, env, device: str, tensorboard: str | None = None):
    """sb3-contrib's MaskablePPO on ``env``, the actor and the critic each ``net_arch``."""
    from sb3_contrib import MaskablePPO

    from atlatl_marl.learn.nets import NETS

    policy_kwargs = dict(features_extractor_class=NETS[config.net], normalize_images=False,
                         net_arch=dict(pi=list(config.net_arch), vf=list(config.net_arch)))
    return MaskablePPO("MlpPolicy", env, learning_rate=config.learning_rate, gamma=config.gamma,
                       n_steps=config.ppo_n_steps, n_epochs=PPO_EPOCHS, batch_size=config.batch_size,
                       seed=config.seed, policy_kwargs=policy_kwargs, tensorboard_log=tensorboard, device=device,
                       verbose=0)


def run(run) -> dict:
    """SB3's loop for the run's steps."""
    from atlatl_marl.learn.run_loop import learn_steps

    learn_steps(run, "MASKABLE_PPO")
    return {}


def describe(config) -> str:
    return f"{config.algo} {config.steps:,} steps"


register_algorithm(Algorithm(MASKABLE_PPO, "sb3-contrib's MaskablePPO", build=build, run=run, settings=PPOSettings,
                             sections=lambda config: (ReturnSettings, PPOSettings), check=check, preflight=preflight,
                             describe=describe, activation="tanh", masked=True, in_sweeps=False,
                             extra={"updates_planned": updates_planned}))

__all__ = ["MASKABLE_PPO", "PPOSettings", "PPO_EPOCHS", "build", "run", "updates_planned"]
