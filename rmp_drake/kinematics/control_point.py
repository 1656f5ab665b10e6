"""``ControlPoint``: a collision sphere fixed on a body, validated when it is made.

The one control-point class of the package (``from rmp_drake import ControlPoint``):
:class:`~rmp_drake.kinematics.task_maps.PlantTaskMaps`,
:class:`~rmp_drake.builder.rmpflow_builder.RmpFlowBuilder` and
:func:`~rmp_drake.yumi.model.load_control_points` all use it. Its fields are checked at
construction, so a malformed point names its field at the line that made it instead of
failing inside the first control step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rmp_drake.geometry.limits import MAX_LENGTH


def _finite_number(value: object) -> float | None:
    """``value`` as a float if it is a real number (not a bool), else ``None``."""
    if isinstance(value, bool):
        return None
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


@dataclass(frozen=True)
class ControlPoint:
    """A sphere fixed on a body: a collision-avoidance control point.

    Attributes:
        body: Name of the body it is fixed to (a plant body name).
        p_BC: Centre in the body frame, 3 finite values (m) of magnitude at most
            :data:`~rmp_drake.geometry.limits.MAX_LENGTH`; stored as a tuple of floats.
        radius: Sphere radius (m), finite, ≥ 0 and at most
            :data:`~rmp_drake.geometry.limits.MAX_LENGTH`; stored as a float.
        model_instance: Optional model-instance name, when body names are ambiguous.

    Raises:
        ValueError: naming the field (``body``, ``p_BC``, ``radius``,
            ``model_instance``) and what it must be.
    """

    body: str
    p_BC: tuple[float, float, float]
    radius: float
    model_instance: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.body, str) or not self.body:
            raise ValueError(
                f"ControlPoint.body must be a body name (a non-empty str); got {self.body!r}"
            )
        where = f"ControlPoint on {self.body!r}"
        object.__setattr__(self, "p_BC", _centre(self.p_BC, where))
        radius = _finite_number(self.radius)
        if radius is None:
            raise ValueError(f"{where}: radius must be a number (m); got {self.radius!r}")
        if not math.isfinite(radius) or radius < 0:
            raise ValueError(f"{where}: radius must be finite and ≥ 0 (m); got {radius}")
        if radius > MAX_LENGTH:
            raise ValueError(
                f"{where}: radius is {radius:g} m, beyond the library's bound of {MAX_LENGTH:g} m"
            )
        if self.model_instance is not None and (
            not isinstance(self.model_instance, str) or not self.model_instance
        ):
            raise ValueError(
                f"{where}: model_instance must be None or a model-instance name; "
                f"got {self.model_instance!r}"
            )
        object.__setattr__(self, "radius", radius)


def _centre(p_BC: object, where: str) -> tuple[float, float, float]:
    """``p_BC`` as 3 finite floats; a ValueError names the bad entry otherwise."""
    try:
        values = list(p_BC)  # type: ignore[call-overload]
    except TypeError:
        values = None
    if values is None or len(values) != 3:
        count = "not a sequence" if values is None else f"{len(values)} values"
        raise ValueError(
            f"{where}: p_BC must be 3 values (x, y, z of the centre in the body frame, "
            f"m); got {p_BC!r} ({count})"
        )
    numbers = [_finite_number(v) for v in values]
    for i, (raw, number) in enumerate(zip(values, numbers, strict=True)):
        if number is None:
            raise ValueError(f"{where}: p_BC[{i}] must be a number; got {raw!r}")
        if not math.isfinite(number):
            raise ValueError(f"{where}: p_BC[{i}] is {number} (must be finite)")
        if abs(number) > MAX_LENGTH:
            raise ValueError(
                f"{where}: p_BC[{i}] is {number:g} m, beyond the library's bound of"
                f" {MAX_LENGTH:g} m"
            )
    return tuple(numbers)  # type: ignore[return-value]
