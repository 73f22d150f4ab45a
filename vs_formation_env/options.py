"""The options of the environment faces (:class:`EnvOptions`): each declared once, with its
default, its range and its help text; the task itself is the :class:`~vs_formation_env.config.Scenario`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .config import FIELD_NAMES, check_choice, check_int, check_number, reject_unknown
from .controllers import C1Gains
from .observation import ObsLayout

#: ``absolute``: the action is (v, w); ``residual``: a correction added to C1's action.
ACTION_MODES = ("absolute", "residual")

#: The range of each numeric :class:`EnvOptions` weight, ``name: (low, high, low excluded)``:
#: bounds that keep every reward finite.
OPTION_RANGES = {
    "residual_scale": (0.0, 10.0, False),
    "collision_penalty": (0.0, 1e6, False),
    "tracking_weight": (0.0, 1e3, False),
    "progress_weight": (0.0, 1e3, False),
    "gamma_cap": (0.0, 1e6, True),
}


@dataclass(frozen=True)
class EnvOptions:
    """Options of the environment faces (the task itself is the :class:`Scenario`)."""

    #: ``"absolute"``: the action is (v, w) in m/s and rad/s; ``"residual"``: an action in [-1, 1]^2,
    #: times ``residual_scale`` times the limits, is added to the C1 action.
    action_mode: str = "absolute"
    #: Fraction of (v_max, w_max) that a full residual action adds.
    residual_scale: float = 0.3
    #: End the episode for every robot at the first collision.
    terminate_on_collision: bool = True
    #: Penalty given to a robot that collides (once, at the step it happens).
    collision_penalty: float = 10.0
    #: Cap on Gamma_i in the reward and the observation.
    gamma_cap: float = 10.0
    #: Weight of the tracking term e_i of F_obj in the reward.
    tracking_weight: float = 1.0
    #: Weight of the progress term s' dt (shared equally by the robots).
    progress_weight: float = 1.0
    #: Truncate after this many steps (``None``: the scenario's time limit over dt).
    max_steps: int | None = None
    #: K nearest obstacles in the observation.
    k_obstacles: int = 4
    #: K nearest other robots in the observation.
    k_robots: int = 3
    #: Append the scripted C1 action to each robot's observation.
    include_c1_action: bool = False
    #: Append each listed obstacle's velocity and each listed robot's failed flag to the observation
    #: (for moving obstacles and robot failures).
    observe_dynamics: bool = False
    #: Gains of the C1 controller whose reference (and, in residual mode, action) the env uses.
    c1_gains: C1Gains = dataclasses.field(default_factory=C1Gains)
    #: Control periods an action is held for: the policy decides every ``decision_period`` steps of
    #: ``dt`` while the simulator and C1 keep running at ``dt`` (a residual is added to C1's latest
    #: action at each of them). A face's step then spans that many control periods, its reward is
    #: their sum, and an episode that ends inside the period ends there.
    decision_period: int = 1
    #: The shield, m (0: off): a robot within this distance of a collision (centre to the singular
    #: radius of an obstacle or another robot, under the scenario's collision model) gets C1's action
    #: instead of the policy's. It is part of the task, so a model is evaluated with the shield it
    #: was trained with.
    shield_clearance: float = 0.0

    def __post_init__(self):
        check_choice("action_mode", self.action_mode, ACTION_MODES)
        for name, (low, high, low_open) in OPTION_RANGES.items():
            check_number(name, getattr(self, name), low=low, high=high, low_open=low_open)
        for name in ("terminate_on_collision", "include_c1_action", "observe_dynamics"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.max_steps is not None:
            check_int("max_steps", self.max_steps, low=1, high=10**9)
        check_int("k_obstacles", self.k_obstacles, low=0, high=64)
        check_int("k_robots", self.k_robots, low=0, high=64)
        check_int("decision_period", self.decision_period, low=1, high=10_000)
        check_number("shield_clearance", self.shield_clearance, low=0.0, high=10.0)
        if isinstance(self.c1_gains, dict):  # the table form of to_dict / a config file
            reject_unknown("c1_gains", self.c1_gains, [f.name for f in dataclasses.fields(C1Gains)])
            object.__setattr__(self, "c1_gains", C1Gains(**self.c1_gains))
        if not isinstance(self.c1_gains, C1Gains):
            raise ValueError(f"c1_gains must be a C1Gains or a table of its fields, got {self.c1_gains!r}")

    @property
    def layout(self) -> ObsLayout:
        """The observation layout these options give."""
        return ObsLayout(self.k_obstacles, self.k_robots, self.include_c1_action, self.gamma_cap, self.observe_dynamics)

    def to_dict(self) -> dict[str, Any]:
        """Every field as plain JSON values (the gains as a table); :meth:`from_dict` inverts it."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EnvOptions:
        """Options from :meth:`to_dict`'s form; an unknown key is an error naming the valid ones."""
        if not isinstance(data, dict):
            raise ValueError(f"env options must be a table of fields, got {type(data).__name__}")
        reject_unknown("env options", data, OPTION_NAMES)
        return cls(**data)


OPTION_NAMES = tuple(f.name for f in dataclasses.fields(EnvOptions))


def split_overrides(overrides: dict) -> tuple[dict, dict]:
    """Keyword overrides -> (scenario fields, env options); unknown names are an error."""
    reject_unknown("env", overrides, FIELD_NAMES + OPTION_NAMES)
    return (
        {k: v for k, v in overrides.items() if k in FIELD_NAMES},
        {k: v for k, v in overrides.items() if k in OPTION_NAMES},
    )
