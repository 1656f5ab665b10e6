"""Axis targets: attractors on a frame's axis-direction spaces (Fig. 6, docs/math.md §5.3).

A frame ``F`` with rotation ``R_WF`` has the axis spaces ``a_i = R_WF e_i ∈ R³``
(``ax, ay, az``: the axes as unit vectors in world). An axis target is an attractor on
``x = a_i − a_i,goal``, the space a ``TargetOffsetMap(a_goal)`` child of the axis node
gives. A full pose target is an origin attractor (:class:`AttractorRmp` on
``o − o_goal``) plus axis targets on two axes: two distinct axes fix the orientation.

On unit vectors ``‖x‖ = 2 sin(θ/2) ≤ 2`` for the angle θ between ``a`` and
``a_goal``, so the defaults of :class:`AxisTargetRmp` are scaled to that range. At
``θ = 180°`` exactly the attractor's force is normal to the sphere of unit vectors,
so the pulled-back force vanishes there: an unstable equilibrium (as for any
orientation controller built on axis errors); every other start converges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.rmp import check_finite

#: Axis names and their column index in a rotation matrix.
AXES = {"x": 0, "y": 1, "z": 2}


class AxisTargetRmp(AttractorRmp):
    """:class:`AttractorRmp` on a 3-D axis space ``x = a − a_goal`` (``‖x‖ ≤ 2``).

    The policy is exactly the GDS attractor of docs/math.md §5.3 (eqs. 21, 24–27); only the
    defaults differ, scaled to ``‖x‖ = 2 sin(θ/2)`` (θ the axis angle error): sharpness
    ``η = 2`` so ``‖∇Φ̃‖ = tanh(2‖x‖)`` saturates beyond ~60°, blend and isotropy lengths
    ``σ = σ_α = 0.5`` so the weight rises to ``w_u`` within ~30°, and damping
    ``γ_d = 3 ≈ 2√(γ_p η)`` (slightly over-damped at the goal). ``x`` is in unit-vector
    units: ``gain`` is the acceleration of the axis tip, i.e. ≈ angular acceleration in
    rad/s².

    Args (as :class:`AttractorRmp`'s, with these defaults; units on unit axes):
        gain: ``γ_p ≥ 0``, eq. (21) [``gain``]; 1/s², acceleration of the unit axis tip.
        damping: ``γ_d ≥ 0``, eq. (21) [``eta``]; 1/s.
        sharpness: ``η > 0``, eqs. (24–25) [``alpha``]; dimensionless here.
        weight_goal: ``w_u > 0``, weight at the target [``w_u``].
        weight_far: ``w_l``, weight far from the target, ``0 ≤ w_l ≤ w_u`` [``w_l``].
        blend_length: ``σ > 0`` of ``β``, in ``‖x‖`` units [``sigma``].
        isotropy_length: ``σ_α > 0`` of ``α`` (stretch metric), eq. (26).
        isotropic_floor: ``ε`` of the stretch metric (``> 0`` for it), eq. (26).
        metric: ``"uniform"`` (default, eq. 27) or ``"stretch"`` (eq. 26).

    Example::

        targets = axis_targets(R_WF, R_WF_goal, ("x", "z"))
        leaf = AxisTargetRmp()
        frame.add_child("az_target", TargetOffsetMap(targets.goal[1]), leaf)
    """

    def __init__(
        self,
        *,
        gain: float | np.ndarray = 1.0,
        damping: float | np.ndarray = 3.0,
        sharpness: float | np.ndarray = 2.0,
        weight_goal: float | np.ndarray = 10.0,
        weight_far: float | np.ndarray = 1.0,
        blend_length: float | np.ndarray = 0.5,
        isotropy_length: float | np.ndarray = 0.5,
        isotropic_floor: float | np.ndarray = 0.1,
        metric: str = "uniform",
    ) -> None:
        super().__init__(
            3,
            gain=gain,
            damping=damping,
            sharpness=sharpness,
            weight_goal=weight_goal,
            weight_far=weight_far,
            blend_length=blend_length,
            isotropy_length=isotropy_length,
            isotropic_floor=isotropic_floor,
            metric=metric,
        )


@dataclass(frozen=True)
class AxisTargets:
    """Current and desired axis directions of frames, for axis-target leaves.

    Attributes:
        axes: The axis names, e.g. ``("x", "z")``.
        current: ``R_WF e_i`` per axis, shape ``(..., len(axes), 3)``.
        goal: ``R_WF_goal e_i`` per axis, same shape: the ``TargetOffsetMap`` goals.
    """

    axes: tuple[str, ...]
    current: np.ndarray
    goal: np.ndarray

    @property
    def offset(self) -> np.ndarray:
        """The axis-space states ``x = a − a_goal``, shape ``(..., len(axes), 3)``."""
        return self.current - self.goal

    @property
    def angle(self) -> np.ndarray:
        """The angle errors ``θ = 2 arcsin(‖x‖/2)`` (rad), shape ``(..., len(axes))``."""
        return 2.0 * np.arcsin(np.clip(0.5 * np.linalg.norm(self.offset, axis=-1), 0.0, 1.0))


def _check_rotation(name: str, R: np.ndarray, atol: float) -> np.ndarray:
    R = check_finite(name, R)
    if R.shape[-2:] != (3, 3) or R.ndim not in (2, 3):
        raise ValueError(f"{name} must have shape (3, 3) or (K, 3, 3); got {R.shape}")
    eye_error = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
    if eye_error > atol or np.any(np.linalg.det(R) <= 0):
        raise ValueError(
            f"{name} is not a rotation matrix (RᵀR − I up to {eye_error:.2e}, det > 0 needed)"
        )
    return R


def axis_targets(
    R_WF: np.ndarray,
    R_WF_goal: np.ndarray,
    axes: tuple[str, ...] | str = ("x", "z"),
    atol: float = 1e-6,
) -> AxisTargets:
    """The axis directions of ``R_WF`` and their targets from ``R_WF_goal``.

    Column ``i`` of a rotation ``R_WF`` is frame F's axis ``i`` in world, so axis
    targets are columns of ``R_WF_goal``. Two distinct axes determine the orientation:
    both offsets are zero iff ``R_WF = R_WF_goal``.

    Args:
        R_WF: Current rotation(s), shape ``(3, 3)`` or ``(K, 3, 3)``.
        R_WF_goal: Desired rotation(s), shape ``(3, 3)`` or ``(K, 3, 3)``.
        axes: Axis names from ``"x"``, ``"y"``, ``"z"`` (distinct), e.g. ``("x", "z")``
            or ``"xz"``.
        atol: Tolerance of the rotation-matrix check ``|RᵀR − I| ≤ atol``.

    Returns:
        The current and goal axes, shape ``(len(axes), 3)`` or ``(K, len(axes), 3)``.

    Raises:
        ValueError: naming ``R_WF`` / ``R_WF_goal`` when not rotations of a valid shape,
            or ``axes`` when a name is unknown or repeated.
    """
    names = tuple(axes)
    if not names or any(a not in AXES for a in names) or len(set(names)) != len(names):
        raise ValueError(f"axes must be distinct names from {', '.join(AXES)}; got {axes!r}")
    R = _check_rotation("R_WF", R_WF, atol)
    R_goal = _check_rotation("R_WF_goal", R_WF_goal, atol)
    if R.ndim == 3 and R_goal.ndim == 3 and R.shape[0] != R_goal.shape[0]:
        raise ValueError(f"R_WF has {R.shape[0]} frames but R_WF_goal has {R_goal.shape[0]}")
    columns = [AXES[a] for a in names]
    current = np.swapaxes(R[..., :, columns], -1, -2)  # (..., n_axes, 3)
    goal = np.swapaxes(R_goal[..., :, columns], -1, -2)
    shape = np.broadcast_shapes(current.shape, goal.shape)
    return AxisTargets(
        names, np.broadcast_to(current, shape).copy(), np.broadcast_to(goal, shape).copy()
    )
