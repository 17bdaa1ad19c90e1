"""atlatl-marl: the Atlatl hex combat model as a PettingZoo AEC env, with the paper's agents.

``atlatl_marl.env()`` gives the wrapped AEC env (the generated 5 x 5 board; ``size=L`` or
``scenario=PATH`` for others); ``atlatl_marl.raw_env`` the bare one. The single-agent env (one
faction against a built-in opponent) is registered with Gymnasium as ``atlatl_marl/Atlatl-v0``:
``gymnasium.make("atlatl_marl/Atlatl-v0", size=3)`` once ``atlatl_marl`` is imported. The rules
core (:mod:`atlatl_marl.engine.rules`) and the scenarios (:mod:`atlatl_marl.engine.scenario`)
import no gym code; the envs are loaded on first use, and importing this package does not import
Gymnasium (the registration happens when Gymnasium is imported, before or after this package).
"""

import importlib.util as _importlib_util
import sys as _sys

__version__ = "0.1.0"

#: The single-agent env's Gymnasium id (:class:`atlatl_marl.envs.single_agent.SingleAgentEnv`).
GYMNASIUM_ID = "atlatl_marl/Atlatl-v0"


def __getattr__(name):
    if name in ("env", "raw_env"):
        from atlatl_marl.envs import aec as _aec

        return getattr(_aec, name)
    raise AttributeError(f"module 'atlatl_marl' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


def _register_with_gymnasium(gymnasium) -> None:
    if GYMNASIUM_ID not in gymnasium.registry:
        gymnasium.register(GYMNASIUM_ID, entry_point="atlatl_marl.envs.single_agent:SingleAgentEnv")


class _RegisterWhenGymnasiumLoads:
    """An import finder that steps aside for every module but ``gymnasium``; for that one it
    hands back the ordinary spec with a loader that registers the env once Gymnasium has
    finished loading. So ``import atlatl_marl`` stays cheap (Gymnasium takes about 0.2 s to
    import) and ``gymnasium.make`` finds the env whichever of the two was imported first."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        if self in _sys.meta_path:
            _sys.meta_path.remove(self)
        spec = _importlib_util.find_spec(name)  # the finders that would have found it
        loader = getattr(spec, "loader", None)
        if loader is not None and hasattr(loader, "exec_module"):
            exec_module = loader.exec_module

            def exec_then_register(module):
                exec_module(module)
                if module.__name__ == "gymnasium":
                    _register_with_gymnasium(module)

            loader.exec_module = exec_then_register  # on this loader object only
        return spec


if "gymnasium" in _sys.modules:
    _register_with_gymnasium(_sys.modules["gymnasium"])
elif not any(isinstance(finder, _RegisterWhenGymnasiumLoads) for finder in _sys.meta_path):
    _sys.meta_path.insert(0, _RegisterWhenGymnasiumLoads())


__all__ = ["GYMNASIUM_ID", "env", "raw_env", "__version__"]
