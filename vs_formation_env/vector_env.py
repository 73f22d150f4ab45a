"""Deprecated: the Gymnasium VectorEnv is :mod:`vs_formation_env.gym_vector_env` (this name goes in the
next release)."""

import warnings

from .gym_vector_env import FormationVectorEnv

warnings.warn(
    "vs_formation_env.vector_env is deprecated; import FormationVectorEnv from vs_formation_env.gym_vector_env",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["FormationVectorEnv"]
