"""The largest length the library accepts: obstacle sizes and poses, control-point radii.

A robot's workspace is metres. Beyond :data:`MAX_LENGTH` a value is a unit error or
garbage, and the distance code, which squares lengths, loses its meaning long before it
overflows (a 1e308 sphere makes every squared distance infinite and the first control
step non-finite). At 1 km the squares (1e6 m²) stay exact to ~1e-10 m², far below any
clearance.
"""

import math

__all__ = ["MAX_LENGTH", "length_problem"]

#: Largest length (m) of an obstacle's size, an obstacle's position, a control point's
#: radius or offset.
MAX_LENGTH = 1e3


def length_problem(value: object) -> str | None:
    """Why ``value`` is not a length the library accepts (a finite real number with
    ``|value| <= MAX_LENGTH``), or None when it is one."""
    if isinstance(value, bool):
        return f"must be a number (m); got {value!r}"
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return f"must be a number (m); got {value!r}"
    if not math.isfinite(number):
        return f"must be finite; got {number}"
    if abs(number) > MAX_LENGTH:
        return f"is {number:g} m, beyond the library's bound of {MAX_LENGTH:g} m"
    return None
