"""The options of the environment faces (:class:`EnvOptions`): each declared once, with its
default, its allowed values and its help text; the task itself is the :class:`~vs_formation_env.config.Scenario`.

Each field's ``metadata`` holds its declaration: ``kind`` (``choice``, ``number``, ``integer``,
``switch`` or ``gains``), ``help`` (one line of text, what the trainers' ``--flags`` show),
``range`` (``(low, high, low excluded)`` for a number or an integer), ``choices`` and ``none``
(None is allowed). :func:`check_option` checks a value against it, :data:`OPTION_RANGES` and
:func:`option_help` read it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .config import FIELD_NAMES, check_bool, check_choice, check_int, check_number, reject_unknown
from .controllers import C1Gains
from .observation import ObsLayout

#: ``absolute``: the action is (v, w); ``residual``: a correction added to the base controller's action.
ACTION_MODES = ("absolute", "residual")

#: The scripted controllers a residual can correct (``EnvOptions.residual_base``): the paper's C1, or
#: C1 with the scripted escape from the potential field's deadlock (``controllers.C1EscapePolicy``).
RESIDUAL_BASES = ("c1", "c1_escape")


def _declare(kind: str, help: str, default: Any = dataclasses.MISSING, **meta) -> Any:
    """A field of :class:`EnvOptions` with its declaration in ``metadata`` (see the module's docstring)."""
    metadata = {"kind": kind, "help": " ".join(help.split()), "range": None, "choices": None, "none": False, **meta}
    if kind == "gains":
        return dataclasses.field(default_factory=C1Gains, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _choice(default: str, choices: tuple, help: str) -> Any:
    return _declare("choice", help, default, choices=choices)


def _number(default: float, low: float, high: float, help: str, low_open: bool = False) -> Any:
    return _declare("number", help, default, range=(low, high, low_open))


def _integer(default: int | None, low: int, high: int, help: str, none: bool = False) -> Any:
    return _declare("integer", help, default, range=(low, high, False), none=none)


def _switch(default: bool, help: str) -> Any:
    return _declare("switch", help, default)


@dataclass(frozen=True)
class EnvOptions:
    """Options of the environment faces (the task itself is the :class:`Scenario`). Each field's
    default, range and help text are declared here, once (``dataclasses.fields(EnvOptions)``)."""

    action_mode: str = _choice(
        "absolute",
        ACTION_MODES,
        "'absolute': the action is (v, w) in m/s and rad/s; 'residual': an action in [-1, 1]^2, times "
        "residual_scale times the limits, is added to C1's action (a zero residual is C1).",
    )
    # The ranges of the weights are bounds that keep every reward finite.
    residual_scale: float = _number(0.3, 0.0, 10.0, "Fraction of (v_max, w_max) that a full residual action adds.")
    residual_base: str = _choice(
        "c1",
        RESIDUAL_BASES,
        "The scripted controller the env runs beside the policy: a residual is added to its action, the shield "
        "hands a robot to it, and include_c1_action observes it. 'c1': the paper's C1; 'c1_escape': C1 with "
        "the scripted escape from the potential field's deadlock (a zero residual is that controller bit for bit). "
        "The observation's reference is C1's in both.",
    )
    terminate_on_collision: bool = _switch(True, "End the episode for every robot at the first collision.")
    collision_penalty: float = _number(
        10.0, 0.0, 1e6, "Penalty given to a robot that collides (once, at the step it happens)."
    )
    gamma_cap: float = _number(10.0, 0.0, 1e6, "Cap on Gamma_i in the reward and the observation.", low_open=True)
    tracking_weight: float = _number(1.0, 0.0, 1e3, "Weight of the tracking term e_i of F_obj in the reward.")
    progress_weight: float = _number(1.0, 0.0, 1e3, "Weight of the progress term s' dt (shared equally by the robots).")
    max_steps: int | None = _integer(
        None, 1, 10**9, "Truncate after this many steps (none: the scenario's time limit over dt).", none=True
    )
    k_obstacles: int = _integer(4, 0, 64, "K nearest obstacles in the observation.")
    k_robots: int = _integer(3, 0, 64, "K nearest other robots in the observation.")
    include_c1_action: bool = _switch(False, "Append the scripted C1 action to each robot's observation.")
    observe_dynamics: bool = _switch(
        False,
        "Append each listed obstacle's velocity and each listed robot's failed flag to the observation "
        "(for moving obstacles and robot failures).",
    )
    c1_gains: C1Gains = _declare(
        "gains", "Gains of the C1 controller whose reference (and, in residual mode, action) the env uses."
    )
    decision_period: int = _integer(
        1,
        1,
        10_000,
        "Control periods an action is held for: the policy decides every decision_period steps of dt while "
        "the simulator and C1 keep running at dt (a residual is added to C1's latest action at each of them). "
        "A face's step then spans that many control periods, its reward is their sum, and an episode that "
        "ends inside the period ends there.",
    )
    shield_clearance: float = _number(
        0.0,
        0.0,
        10.0,
        "The shield, m (0: off): a robot within this distance of a collision (centre to the singular radius "
        "of an obstacle or another robot, under the scenario's collision model) gets C1's action instead of "
        "the policy's. It is part of the task, so a model is evaluated with the shield it was trained with.",
    )

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            checked = check_option(f.name, value)
            if checked is not value:  # the gains' table form; a numpy bool as a bool
                object.__setattr__(self, f.name, checked)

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


_FIELDS = {f.name: f for f in dataclasses.fields(EnvOptions)}
OPTION_NAMES = tuple(_FIELDS)

#: The range of each numeric :class:`EnvOptions` option, ``name: (low, high, low excluded)``, read from
#: its declaration (the integer options' ranges are in their declarations too: :func:`declaration`).
OPTION_RANGES = {name: f.metadata["range"] for name, f in _FIELDS.items() if f.metadata["kind"] == "number"}


def declaration(name: str) -> dataclasses.Field:
    """The field of :class:`EnvOptions` named ``name`` (its default, and its declaration in ``metadata``)."""
    reject_unknown("env options", {name: None}, OPTION_NAMES)
    return _FIELDS[name]


def option_default(name: str) -> Any:
    """The declared default of option ``name``."""
    f = declaration(name)
    return f.default if f.default is not dataclasses.MISSING else f.default_factory()


def option_help(name: str) -> str:
    """The declared help text of option ``name`` (one line)."""
    return declaration(name).metadata["help"]


def check_option(name: str, value: Any, label: str | None = None) -> Any:
    """``value`` checked against the declaration of option ``name``: a ValueError naming ``label``
    (default ``name``) and what is allowed. Returns ``value``, the gains' table form as :class:`C1Gains`
    and a switch as a Python bool."""
    meta = declaration(name).metadata
    label = name if label is None else label
    kind = meta["kind"]
    if meta["none"] and value is None:
        return value
    if kind == "choice":
        check_choice(label, value, meta["choices"])
    elif kind == "switch":
        return check_bool(label, value)
    elif kind == "number":
        low, high, low_open = meta["range"]
        check_number(label, value, low=low, high=high, low_open=low_open)
    elif kind == "integer":
        low, high, _ = meta["range"]
        check_int(label, value, low=low, high=high)
    elif kind == "gains":
        if isinstance(value, dict):  # the table form of to_dict / a config file
            reject_unknown(label, value, [f.name for f in dataclasses.fields(C1Gains)])
            return C1Gains(**value)
        if not isinstance(value, C1Gains):
            raise ValueError(f"{label} must be a C1Gains or a table of its fields, got {value!r}")
    return value


def split_overrides(overrides: dict) -> tuple[dict, dict]:
    """Keyword overrides -> (scenario fields, env options); unknown names are an error."""
    reject_unknown("env", overrides, FIELD_NAMES + OPTION_NAMES)
    return (
        {k: v for k, v in overrides.items() if k in FIELD_NAMES},
        {k: v for k, v in overrides.items() if k in OPTION_NAMES},
    )
