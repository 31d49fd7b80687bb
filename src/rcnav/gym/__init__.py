"""A Gymnasium environment on the batched simulator: `gymnasium.make("rcnav/RoomNav-v0")`.

The task itself (`rcnav.gym.core`) and the RC-HC policy adapter (`rcnav.gym.policy`) need no
Gymnasium; `RoomNavEnv` and `RoomNavVectorEnv` do (`pip install "rcnav[gym]"`).
"""

from __future__ import annotations

import importlib
import importlib.util

from rcnav.errors import RcnavError

ENV_ID = "rcnav/RoomNav-v0"
INSTALL_HINT = 'the Gymnasium environment needs gymnasium: pip install "rcnav[gym]"'


class GymnasiumMissing(RcnavError, ImportError):
    """Gymnasium is not installed."""


def require_gymnasium():
    """The gymnasium module, or GymnasiumMissing with the one-line install hint."""
    try:
        return importlib.import_module("gymnasium")
    except ImportError:
        raise GymnasiumMissing(INSTALL_HINT) from None


def register() -> bool:
    """Register rcnav/RoomNav-v0 with Gymnasium if it is installed (importing nothing else)."""
    if importlib.util.find_spec("gymnasium") is None:
        return False
    from gymnasium.envs.registration import register as gym_register
    from gymnasium.envs.registration import registry

    if ENV_ID not in registry:
        gym_register(
            id=ENV_ID,
            entry_point="rcnav.gym.env:RoomNavEnv",
            vector_entry_point="rcnav.gym.vector:RoomNavVectorEnv",
        )
    return True


def __getattr__(name: str):
    if name == "RoomNavEnv":
        from rcnav.gym.env import RoomNavEnv

        return RoomNavEnv
    if name == "RoomNavVectorEnv":
        from rcnav.gym.vector import RoomNavVectorEnv

        return RoomNavVectorEnv
    if name == "RCHCPolicy":
        from rcnav.gym.policy import RCHCPolicy

        return RCHCPolicy
    raise AttributeError(f"module 'rcnav.gym' has no attribute {name!r}")


__all__ = [
    "ENV_ID",
    "INSTALL_HINT",
    "GymnasiumMissing",
    "RCHCPolicy",
    "RoomNavEnv",
    "RoomNavVectorEnv",
    "register",
    "require_gymnasium",
]
