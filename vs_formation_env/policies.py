"""Scripted policies: the one registry every CLI reads, and a face over the PettingZoo env's dicts.

A batched policy is any object with ``reset(sim, env_ids=None)`` and
``act(sim) -> (B, N, 2)`` actions in m/s and rad/s (:mod:`.controllers`).
:data:`POLICIES` names the built-in ones; :func:`policy_factory` also accepts
``module:callable`` for a user's own (a learned policy plugs in the same way).
A new controller is one class in :mod:`.controllers` and one entry here.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import numpy as np

from .controllers import C1EscapePolicy, C1Policy, C2Policy, RandomPolicy, ZeroPolicy

#: name -> factory of a batched policy (called with no arguments).
POLICIES: dict[str, Callable[[], Any]] = {
    "c1": C1Policy,
    "c1_escape": C1EscapePolicy,
    "c2": C2Policy,
    "zero": ZeroPolicy,
    "random": RandomPolicy,
}


def policy_factory(spec: str) -> Callable[[], Any]:
    """The factory for a registered name or a ``module:callable`` spec.

    :raises ValueError: naming the spec and what is allowed, for an unknown name,
        a module or attribute that cannot be imported, or an attribute that is not callable.
    """
    if not isinstance(spec, str):
        raise ValueError(f"policy must be a name or 'module:callable', got {spec!r}")
    if spec in POLICIES:
        return POLICIES[spec]
    if ":" not in spec:
        raise ValueError(f"unknown policy {spec!r}; use one of {', '.join(POLICIES)} or module:callable")
    module, _, attr = spec.partition(":")
    if not module or not attr:
        raise ValueError(f"policy {spec!r} must be a registered name ({', '.join(POLICIES)}) or 'module:callable'")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ValueError(f"cannot import policy {spec!r}: {exc}") from None
    if not callable(factory):
        raise ValueError(f"policy {spec!r} is not callable")
    return factory


def build_policy(spec: str, **kwargs) -> Any:
    """Build the policy of ``spec`` (see :func:`policy_factory`) and check that it is one: an object
    with ``reset(sim, env_ids=None)`` and ``act(sim) -> (B, N, 2)`` actions.

    :raises ValueError: naming the spec, when the factory fails or builds something else.
    """
    factory = policy_factory(spec)
    try:
        policy = factory(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"policy {spec!r} could not be built: {exc}") from None
    missing = [m for m in ("reset", "act") if not callable(getattr(policy, m, None))]
    if missing:
        raise ValueError(
            f"policy {spec!r} built {type(policy).__name__!r}, which has no {' or '.join(missing)}(); a policy "
            "needs reset(sim, env_ids=None) and act(sim) -> (B, N, 2) actions (see vs_formation_env.policies)"
        )
    return policy


class ScriptedPolicy:
    """``act(observations) -> actions`` for a :class:`FormationParallelEnv`, bound to that env.

    The env's own base controller (``c1``, or ``c1_escape`` with ``residual_base="c1_escape"``)
    returns the env's action of it (with the env's gains); any other registered policy runs
    on the env's simulator, reset at the start of each episode. In residual
    mode the returned action is the residual that gives the policy's (v, w):
    zero for the base, which reproduces it exactly.
    """

    def __init__(self, name: str, env, **kwargs):
        if name not in POLICIES:
            raise ValueError(f"scripted policy must be one of {', '.join(POLICIES)}; got {name!r}")
        self.name, self.env = name, env.unwrapped if hasattr(env, "unwrapped") else env
        # the env's own base controller (C1 by default, EnvOptions.residual_base) is the env's action
        self._policy = None if name == self.env.options.residual_base else POLICIES[name](**kwargs)
        self._epoch = -1  # the simulator's reset count the policy was last reset at

    def act(self, observations=None) -> dict:
        env = self.env
        core = env.core
        if self._policy is None:
            physical = core.base[0]
        else:
            if core.sim.epochs[0] != self._epoch:
                self._policy.reset(core.sim)
                self._epoch = int(core.sim.epochs[0])
            physical = self._policy.act(core.sim)[0]
        if env.options.action_mode == "residual":
            lim = core.sim.limits[0] * env.options.residual_scale
            out = np.zeros_like(physical) if self._policy is None else np.clip((physical - core.base[0]) / lim, -1, 1)
        else:
            out = physical
        # float64: the env then applies exactly the batched controller's action
        return {a: out[i].copy() for i, a in enumerate(env.agents)}


def scripted_policy(name: str, env, **kwargs) -> ScriptedPolicy:
    """A registered scripted policy (``"c1"``: the paper's controller) over ``env``'s dicts.

    ``kwargs`` go to the policy's constructor, e.g. ``gains=C2Gains(k=2.0)`` for ``"c2"``.
    """
    return ScriptedPolicy(name, env, **kwargs)
