"""Deprecated: the SB3 VecEnv is :mod:`vs_formation_env.sb3_vec_env` (this name goes in the next release)."""

import warnings

from .sb3_vec_env import FormationVecEnv

warnings.warn(
    "vs_formation_env.vector is deprecated; import FormationVecEnv from vs_formation_env.sb3_vec_env",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["FormationVecEnv"]
