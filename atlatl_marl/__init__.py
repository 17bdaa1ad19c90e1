"""atlatl-marl: the Atlatl hex combat model as a PettingZoo AEC env, with the paper's agents.

``atlatl_marl.env(size=L)`` or ``atlatl_marl.env(scenario=PATH)`` gives the wrapped AEC env;
``atlatl_marl.raw_env`` the bare one. The rules core (:mod:`atlatl_marl.engine.rules`) and the
scenarios (:mod:`atlatl_marl.engine.scenario`) import no gym code; the env is loaded on first use.
"""

__version__ = "0.1.0"


def __getattr__(name):
    if name in ("env", "raw_env"):
        from atlatl_marl.envs import aec as _aec

        return getattr(_aec, name)
    raise AttributeError(f"module 'atlatl_marl' has no attribute {name!r}")


__all__ = ["env", "raw_env", "__version__"]
