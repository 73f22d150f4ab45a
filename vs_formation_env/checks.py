"""The checks of every value a user gives, written once: numbers, integers, switches, choices,
table keys and arrays of numbers.

Each raises ``ValueError`` naming the field and what is allowed. A bool is never a number here
(``True`` is not read as 1), a string never one either (numpy would read ``"1"`` as 1.0), and an
integer too large for a float is out of range rather than an ``OverflowError``. The error text shows
a value within :data:`SHOWN_CHARS` characters (a huge or deeply nested one is cut, never a
``RecursionError``). :mod:`.config` names them all for the rest of the package; :mod:`.paths`, below
it, takes them from here.
"""

from __future__ import annotations

import difflib
import math
import reprlib
from collections.abc import Mapping
from typing import Any

import numpy as np

#: The longest text of a value in an error message.
SHOWN_CHARS = 80
_SHOWN = reprlib.Repr()
_SHOWN.maxlevel, _SHOWN.maxlist, _SHOWN.maxtuple, _SHOWN.maxdict = 3, 8, 8, 8
_SHOWN.maxstring, _SHOWN.maxlong, _SHOWN.maxother = SHOWN_CHARS, 40, SHOWN_CHARS

#: Up to this many entries, :func:`all_finite` sums a Python list (a third of ``ndarray.sum``'s
#: fixed cost, which dominates for one env's actions).
SMALL_ARRAY = 64
_REAL_TYPES = (int, float, np.integer, np.floating)
_BOOL_TYPES = (bool, np.bool_)


def shown(value: Any) -> str:
    """``repr(value)`` for an error message: at most about :data:`SHOWN_CHARS` characters, nested
    containers shown three levels deep."""
    text = _SHOWN.repr(value)
    return text if len(text) <= 2 * SHOWN_CHARS else text[: 2 * SHOWN_CHARS] + "..."


def real(value: Any) -> float | None:
    """``value`` as a float when it is a real number (a Python or numpy int or float, not a bool),
    else None. An integer too large for a float is ``+-inf``."""
    if isinstance(value, _BOOL_TYPES) or not isinstance(value, _REAL_TYPES):
        return None
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def reals_only(value: Any) -> bool:
    """Whether every entry of ``value`` (a number, an array, an array-like or nested lists and
    tuples) is a real number: no bool, string, None or complex (``np.asarray(.., float)`` would take
    ``True`` as 1.0 and ``"1"`` as 1.0). It walks the nesting with a stack, so any depth is safe."""
    if type(value) is np.ndarray and value.dtype.kind in "fiu":  # the common case, first
        return True
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, _BOOL_TYPES):
            return False
        if isinstance(v, _REAL_TYPES):
            continue
        if isinstance(v, (list, tuple)):
            stack.extend(v)
            continue
        if isinstance(v, (str, bytes, Mapping)) or v is None:
            return False
        try:
            a = np.asarray(v)  # an array or an array-like (a tensor, a memoryview)
        except Exception:  # noqa: BLE001 - whatever it is, it is not an array of numbers
            return False
        if a.dtype.kind in "fiu":
            continue
        if a.dtype.kind != "O" or a.ndim == 0:
            return False
        stack.extend(a.ravel().tolist())  # an object array: look at each entry
    return True


def real_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a float64 array of real numbers, or a ValueError naming ``name``: an entry that
    is not a real number (:func:`reals_only`), ragged rows, or an integer too large for a float.
    The caller checks the shape and finiteness."""
    if not reals_only(value):
        raise ValueError(f"{name} must hold real numbers only (no bools, strings or None), got {shown(value)}")
    try:
        return np.asarray(value, dtype=np.float64)
    except OverflowError:
        raise ValueError(f"{name} must hold finite numbers, got an integer too large for a float") from None
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers with rows of equal length, got {shown(value)}") from None


def all_finite(a: np.ndarray) -> bool:
    """Whether every entry of the float array ``a`` is finite. The sum is the cheap test (it is
    finite when every entry is, unless it overflows); only a non-finite sum looks at each entry."""
    total = sum(a.ravel().tolist()) if a.size <= SMALL_ARRAY else a.sum()
    return math.isfinite(total) or bool(np.isfinite(a).all())


def check_number(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a float, or a ValueError naming ``name`` and the allowed range (a bool, a string
    or an integer beyond the float range is refused, not converted)."""
    lo_b = "(" if low_open else "["
    hi_b = ")" if high_open else "]"
    allowed = f"{lo_b}{'-inf' if low is None else low}, {'inf' if high is None else high}{hi_b}"
    v = real(value)
    if v is None:
        raise ValueError(f"{name} must be a number in {allowed}, got {shown(value)}")
    ok = math.isfinite(v)
    if ok and low is not None:
        ok = v > low if low_open else v >= low
    if ok and high is not None:
        ok = v < high if high_open else v <= high
    if not ok:
        raise ValueError(f"{name} must be a finite number in {allowed}, got {shown(value)}")
    return v


def check_int(name: str, value: Any, *, low: int, high: int | None = None) -> int:
    """``value`` as an int in ``[low, high]``, or a ValueError naming ``name`` (a bool or a float,
    even a whole one, is refused)."""
    if (
        isinstance(value, _BOOL_TYPES)
        or not isinstance(value, (int, np.integer))
        or value < low
        or (high is not None and value > high)
    ):
        allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be an integer {allowed}, got {shown(value)}")
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    """``value`` as a bool when it is one (Python's or numpy's), else a ValueError naming ``name``: a
    switch is never read from a truthy string or number (``'no'`` is not True)."""
    if not isinstance(value, _BOOL_TYPES):
        raise ValueError(f"{name} must be True or False, got {shown(value)}")
    return bool(value)


def check_choice(name: str, value: Any, choices: tuple) -> Any:
    """The entry of ``choices`` equal to ``value``, or a ValueError naming ``name`` and the choices.
    A bool never matches a number (``True`` is not the choice 1)."""
    for c in choices:
        if isinstance(value, _BOOL_TYPES) != isinstance(c, bool):
            continue
        try:
            if bool(value == c):
                return c
        except (TypeError, ValueError):  # an array, or a type that cannot be compared
            continue
    raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {shown(value)}")


def reject_unknown(where: str, given: Mapping, allowed) -> None:
    """A ValueError naming ``where``, the keys of ``given`` not in ``allowed`` (each with the valid
    key it most resembles, where one is close: a typo) and the valid keys."""
    unknown = sorted(map(str, set(given) - set(allowed)))
    if unknown:
        valid = sorted(map(str, allowed))
        close = {k: m[0] for k in unknown if (m := difflib.get_close_matches(k, valid, n=1))}
        if len(unknown) == 1 and close:
            guess = f" (did you mean {close[unknown[0]]!r}?)"
        else:
            guess = f" (did you mean {', '.join(f'{v!r} for {k!r}' for k, v in close.items())}?)" if close else ""
        raise ValueError(f"{where}: unknown key(s) {unknown}{guess}; valid keys: {', '.join(valid)}")
