"""The obstacle potential ``Gamma`` and its gradient, paper eqs. (5)-(7).

For one round obstacle with centre ``p``, singular radius ``r`` and detection
radius ``R > r > 0``, at a robot position ``q`` with ``d = |q - p|``:

    Gamma = ((d^2 - R^2) / (d^2 - r^2))^2                         r < d <= R
    Gamma = 0                                                      d > R
    dGamma/dq = 4 (R^2 - r^2)(d^2 - R^2) / (d^2 - r^2)^3 * (q - p)   r < d <= R

``Gamma`` is singular at ``d = r`` (a collision in the paper's point model).
Numerical floor: ``d^2 - r^2`` is bounded below by ``SINGULAR_FLOOR * r^2``, so
at and inside the singular radius ``Gamma`` and its gradient are huge but
finite and the gradient still points towards the obstacle centre (the virtual
force ``-grad Gamma`` pushes out). At ``d = 0`` the direction is undefined
and the gradient is zero. Several obstacles (and the other robots, each a
round obstacle) add up.
"""

from __future__ import annotations

from ._jit import jit

#: Lower bound on ``(d^2 - r^2) / r^2`` in :func:`gamma_term` (see module docstring).
SINGULAR_FLOOR = 1e-12


@jit
def gamma_term(dx, dy, r, R):
    """``Gamma`` and its gradient for one obstacle; ``(dx, dy) = q - p``.

    Returns ``(Gamma, dGamma/dx, dGamma/dy)``.
    """
    d2 = dx * dx + dy * dy
    R2 = R * R
    if d2 > R2:
        return 0.0, 0.0, 0.0
    r2 = r * r
    den = d2 - r2
    floor = SINGULAR_FLOOR * r2
    if den < floor:
        den = floor
    num = d2 - R2
    ratio = num / den
    coef = 4.0 * (R2 - r2) * num / (den * den * den)
    return ratio * ratio, coef * dx, coef * dy


@jit
def in_singular_region(d2, r):
    """True where ``d^2 - r^2 <= SINGULAR_FLOOR r^2``: at (or within round-off of) the singular
    radius, where :func:`gamma_term` is floored. This is a collision in the paper's model."""
    return d2 - r * r <= SINGULAR_FLOOR * r * r
