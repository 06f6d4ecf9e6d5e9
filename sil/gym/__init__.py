"""Gymnasium environment ``rovertrac/Traction-v0`` (docs/gym.md); importing this registers it.

    import gymnasium, sil.gym
    env = gymnasium.make("rovertrac/Traction-v0", scenario="scenarios/thesis-ch5-case1.yaml",
                         variant="optimal", action_mode="residual")

Needs the ``gym`` extra (``pip install "rovertrac[gym]"``).
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError:  # pragma: no cover - the extra is not installed
    raise ImportError("sil.gym needs gymnasium: pip install 'rovertrac[gym]'") from None

from sil.gym.env import ENV_ID, TractionEnv

__all__ = ["ENV_ID", "TractionEnv"]

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="sil.gym.env:TractionEnv", disable_env_checker=False)
