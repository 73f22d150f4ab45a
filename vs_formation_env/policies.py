"""Scripted baselines over the PettingZoo env's dicts: ``scripted_policy("c1" | "c2", env)``."""

from __future__ import annotations

import numpy as np

from .controllers import C2Gains, C2Policy


class ScriptedPolicy:
    """``act(observations) -> actions`` for a :class:`FormationParallelEnv`, bound to that env.

    ``c1`` returns the env's own C1 action (the controller whose reference the
    observations carry); ``c2`` runs the comparison controller on the env's
    simulator. In residual mode the C1 policy returns the zero residual, which
    reproduces C1 exactly.
    """

    def __init__(self, name: str, env, c2_gains: C2Gains | None = None):
        if name not in ("c1", "c2"):
            raise ValueError(f"scripted policy must be 'c1' or 'c2', got {name!r}")
        self.name, self.env = name, env.unwrapped if hasattr(env, "unwrapped") else env
        self._c2 = C2Policy(c2_gains) if name == "c2" else None

    def act(self, observations=None) -> dict:
        env = self.env
        core = env.core
        if self.name == "c1":
            physical = core.base[0]
        else:
            if self._c2._action.shape[:2] != (1, core.sim.n_robots):
                self._c2.reset(core.sim)
            physical = self._c2.act(core.sim)[0]
        if env.options.action_mode == "residual":
            lim = core.sim.limits[0] * env.options.residual_scale
            out = np.zeros_like(physical) if self.name == "c1" else np.clip((physical - core.base[0]) / lim, -1, 1)
        else:
            out = physical
        # float64: the env then applies exactly the batched controller's action
        return {a: out[i].copy() for i, a in enumerate(env.agents)}


def scripted_policy(name: str, env, **kwargs) -> ScriptedPolicy:
    """The paper's controller (``"c1"``) or its comparison (``"c2"``) as a policy over ``env``'s dicts."""
    return ScriptedPolicy(name, env, **kwargs)
