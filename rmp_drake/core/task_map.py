"""Task maps: the edges ``y = ψ(x)`` of an RMP-tree, giving ``y``, ``J`` and ``J̇ẋ``.

A task map takes its parent's state as ``K_p`` instances of an ``n``-dimensional space,
``x, ẋ`` of shape ``(K_p, n)``, and returns ``K`` instances of an ``m``-dimensional
space. The batch axis broadcasts like numpy's: either ``K_p == 1`` (every child
instance depends on the one parent point, e.g. ``K`` distances from one particle to
``K`` obstacles) or ``K_p == K`` (instance ``k`` depends on parent instance ``k`` only,
e.g. a distance per control point).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rmp_drake.core.derivatives import (
    _CENTRAL_STEP,
    check_method,
    directional_derivative,
)


@dataclass(frozen=True)
class TaskMapValue:
    """A task map evaluated at a parent state.

    Attributes:
        y: Child coordinates, shape ``(K, m)``.
        J: Jacobians ``∂y/∂x``, shape ``(K, m, n)``.
        Jdot_xdot: Velocity products ``J̇ẋ``, shape ``(K, m)``.
        affine: Whether the map is affine, so ``J̇ẋ = 0`` identically (the pullback then
            leaves out its ``− M J̇ẋ`` term, docs/math.md §1.3).
    """

    y: np.ndarray
    J: np.ndarray
    Jdot_xdot: np.ndarray
    affine: bool = False

    def velocity(self, xd: np.ndarray) -> np.ndarray:
        """Pushes a parent velocity forward: ``ẏ = J ẋ``, shape ``(K, m)``.

        Args:
            xd: Parent velocity, shape ``(K_p, n)`` with ``K_p`` 1 or ``K``.
        """
        J = self.J
        K, m, n = J.shape
        if xd.shape[0] == 1:  # one parent point: one matrix-vector product
            return (J.reshape(K * m, n) @ xd[0]).reshape(K, m)
        return np.matmul(J, xd[:, :, None])[:, :, 0]

    @classmethod
    def _trusted(
        cls, y: np.ndarray, J: np.ndarray, Jdot_xdot: np.ndarray, affine: bool
    ) -> TaskMapValue:
        """The same value as the constructor's, stored without the frozen-dataclass
        ``__setattr__`` round trips (for the maps of this package, per evaluation)."""
        value = object.__new__(cls)
        value.__dict__.update(y=y, J=J, Jdot_xdot=Jdot_xdot, affine=affine)
        return value


_ZEROS: dict[tuple[int, int], np.ndarray] = {}


def _zeros(K: int, m: int) -> np.ndarray:
    """A read-only ``(K, m)`` array of zeros, shared (the ``J̇ẋ`` of affine maps)."""
    zeros = _ZEROS.get((K, m))
    if zeros is None:
        zeros = _ZEROS[(K, m)] = np.zeros((K, m))
        zeros.flags.writeable = False
    return zeros


class TaskMap(ABC):
    """A smooth map from a parent space to ``batch_size`` instances of a child space."""

    #: Dimension ``m`` of one child instance.
    output_dim: int
    #: Number ``K`` of child instances, or ``None`` when it equals the parent's.
    batch_size: int | None
    #: Dimension ``n`` of the parent space it takes, or ``None`` when any (checked by
    #: :meth:`~rmp_drake.core.tree.RmpNode.add_child`).
    input_dim: int | None = None

    @abstractmethod
    def __call__(self, x: np.ndarray, xd: np.ndarray) -> TaskMapValue:
        """Evaluates the map at the parent state.

        Args:
            x: Parent coordinates, shape ``(K_p, n)``.
            xd: Parent velocities, shape ``(K_p, n)``.
        """


class AffineMap(TaskMap):
    """``y_k = A_k x + b_k``: e.g. ``x − x_goal`` (``A = I``, ``b = −x_goal``). ``J̇ẋ = 0``.

    Args:
        A: Shape ``(K, m, n)``, or ``(m, n)`` for one instance.
        b: Shape ``(K, m)``, or ``(m,)``; zero when omitted.
    """

    def __init__(self, A: np.ndarray, b: np.ndarray | None = None) -> None:
        A = np.array(A, dtype=float)  # a copy: made read-only below
        if A.ndim == 2:
            A = A[None]
        if A.ndim != 3:
            raise ValueError(f"AffineMap: A must have shape (K, m, n) or (m, n); got {A.shape}")
        b = np.zeros(A.shape[:2]) if b is None else np.array(b, dtype=float).reshape(A.shape[:2])
        self.A, self.b = A, b
        self.output_dim = A.shape[1]
        self.batch_size = A.shape[0]
        self.input_dim = A.shape[2]
        K, m, n = A.shape
        # The stacked rows (one product for K instances of one parent point) and the
        # shared zero J̇ẋ; read-only, as the A and b every evaluation returns.
        self._A_rows = A.reshape(K * m, n)
        self._b_flat = b.reshape(K * m)
        for array in (self.A, self.b):
            array.flags.writeable = False
        self._zero_jdot = _zeros(K, m)

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> TaskMapValue:
        """Evaluates ``A x + b`` (see :class:`TaskMap`)."""
        A = self.A
        K, m, n = A.shape
        if x.shape[0] == 1:  # one parent point: one matrix-vector product
            y = (self._A_rows @ x[0] + self._b_flat).reshape(K, m)
        else:
            y = np.matmul(A, x[:, :, None])[:, :, 0] + self.b
        return TaskMapValue._trusted(y, A, self._zero_jdot, True)


class TargetOffsetMap(AffineMap):
    """``y = x − x_goal``: the attractor spaces of docs/math.md §5.3 (goal at the origin).

    Args:
        goal: Shape ``(m,)`` or ``(K, m)`` for ``K`` goals on one parent point.
    """

    def __init__(self, goal: np.ndarray) -> None:
        goal = np.atleast_2d(np.asarray(goal, dtype=float))
        K, m = goal.shape
        super().__init__(np.broadcast_to(np.eye(m), (K, m, m)).copy(), -goal)


class SphereDistanceMap(TaskMap):
    """Distances from one point to ``K`` spheres (circles in 2-D), metric or normalized.

    - ``normalized=False`` (default): the signed distance to the surface,
      ``s_k = ‖x − c_k‖ − r_k`` (length units), ``J_k = n̂_kᵀ`` and
      ``J̇ẋ_k = (‖ẋ‖² − (n̂_k·ẋ)²)/‖x − c_k‖`` (the curvature of the distance function).
    - ``normalized=True``: the authors' reference convention, ``s_k = ‖x − c_k‖/r_k − 1``
      (dimensionless: 0 on the surface, 1 one radius out), i.e. the metric distance
      divided by ``r_k``; ``J`` and ``J̇ẋ`` are divided by ``r_k`` too. Radii must be
      ``> 0``. A leaf tuned for this distance works on the metric one after the
      conversion docs/policies.md gives (e.g. :class:`BarrierCollisionRmp`: ``ε R²``,
      ``α R⁸``, ``s_min R``).

    Undefined at a sphere's centre: raises there.

    Args:
        centers: Shape ``(K, d)``.
        radii: Shape ``(K,)`` (or one radius for all).
        normalized: Divide the distance by the radius (see above).
    """

    def __init__(self, centers: np.ndarray, radii: np.ndarray, normalized: bool = False) -> None:
        self.centers = np.atleast_2d(np.asarray(centers, dtype=float))
        self.radii = np.broadcast_to(np.asarray(radii, dtype=float), self.centers.shape[:1]).copy()
        if not np.all(np.isfinite(self.centers)) or not np.all(np.isfinite(self.radii)):
            raise ValueError("SphereDistanceMap: centers and radii must be finite")
        if np.any(self.radii < 0):
            raise ValueError(f"SphereDistanceMap: radii must be ≥ 0; got {self.radii}")
        self.normalized = bool(normalized)
        if self.normalized and np.any(self.radii <= 0):
            raise ValueError(
                f"SphereDistanceMap: normalized=True divides by the radii, which must be > 0; "
                f"got {self.radii}"
            )
        self.output_dim = 1
        self.batch_size = self.centers.shape[0]
        self.input_dim = self.centers.shape[1]

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> TaskMapValue:
        """Evaluates the distances (see :class:`TaskMap`); ``x`` is one point or ``K``."""
        delta = x - self.centers  # (K, d)
        norm = np.linalg.norm(delta, axis=1)
        if np.any(norm == 0.0):
            raise ValueError("SphereDistanceMap: the point is at a sphere's centre")
        n = delta / norm[:, None]
        v = np.broadcast_to(xd, delta.shape)
        n_dot_v = np.sum(n * v, axis=1)
        jdot = (np.sum(v * v, axis=1) - n_dot_v**2) / norm
        if self.normalized:  # s = ‖x − c‖/R − 1: every derivative divided by R
            R = self.radii
            return TaskMapValue(
                (norm / R - 1.0)[:, None], (n / R[:, None])[:, None, :], (jdot / R)[:, None]
            )
        return TaskMapValue((norm - self.radii)[:, None], n[:, None, :], jdot[:, None])


class CallableMap(TaskMap):
    """A task map from user callables, applied to every parent instance.

    ``J`` and ``J̇ẋ`` come from the callables when given, else numerically:
    ``J`` column by column and ``J̇ẋ = d/dt (J(x + tẋ) ẋ)`` (see
    :mod:`rmp_drake.core.derivatives` for the methods and their accuracy).

    Args:
        psi: ``ψ(x) -> y`` for one instance, ``(n,) -> (m,)``.
        output_dim: ``m``.
        jacobian: Optional ``J(x) -> (m, n)``.
        jdot_xdot: Optional ``J̇ẋ(x, ẋ) -> (m,)``.
        method: Numerical method where a derivative is not given.
    """

    def __init__(
        self,
        psi: Callable[[np.ndarray], np.ndarray],
        output_dim: int,
        jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        jdot_xdot: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        method: str = "complex_step",
    ) -> None:
        check_method(method)
        self.psi, self.jacobian, self.jdot_xdot, self.method = psi, jacobian, jdot_xdot, method
        self.output_dim = int(output_dim)
        self.batch_size = None

    def _jacobian(self, x: np.ndarray) -> np.ndarray:
        if self.jacobian is not None:
            return np.asarray(self.jacobian(x), dtype=float).reshape(self.output_dim, x.size)
        cols = [directional_derivative(self.psi, x, e, self.method) for e in np.eye(x.size)]
        return np.stack(cols, axis=-1).reshape(self.output_dim, x.size)

    def _jdot_xdot(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        if self.jdot_xdot is not None:
            return np.asarray(self.jdot_xdot(x, xd), dtype=float).reshape(self.output_dim)
        # J̇ẋ is the second derivative of ψ along ẋ. The inner first derivative J(x)ẋ is
        # exact (given J, or by complex step); the outer one is a central difference,
        # accurate to ~ε^{2/3} relative.
        if self.jacobian is not None:

            def velocity(p):
                return np.asarray(self.jacobian(p)).reshape(self.output_dim, -1) @ xd
        elif self.method == "complex_step":

            def velocity(p):
                return directional_derivative(self.psi, p, xd, "complex_step")
        else:
            norm = max(float(np.linalg.norm(xd)), 1e-300)
            h = np.finfo(float).eps ** 0.25 * max(1.0, float(np.linalg.norm(x))) / norm
            psi = self.psi
            second = np.asarray(psi(x + h * xd)) - 2 * np.asarray(psi(x)) + psi(x - h * xd)
            return (second / h**2).reshape(self.output_dim)
        norm = max(float(np.linalg.norm(xd)), 1e-300)
        h = _CENTRAL_STEP * max(1.0, float(np.linalg.norm(x))) / norm
        return ((velocity(x + h * xd) - velocity(x - h * xd)) / (2 * h)).reshape(self.output_dim)

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> TaskMapValue:
        """Evaluates ``ψ`` per parent instance (see :class:`TaskMap`)."""
        ys, Js, jds = [], [], []
        for xi, xdi in zip(x, xd, strict=True):
            ys.append(np.asarray(self.psi(xi), dtype=float).reshape(self.output_dim))
            Js.append(self._jacobian(xi))
            jds.append(self._jdot_xdot(xi, xdi))
        return TaskMapValue(np.stack(ys), np.stack(Js), np.stack(jds))


class PrecomputedMap(TaskMap):
    """A task map whose value at the current state was computed elsewhere (e.g. by Drake).

    It returns the stored ``(y, J, J̇ẋ)`` whatever state it is called with: set
    :attr:`value` before each evaluation of the tree.

    Args:
        value: The map's value at the state the tree will be evaluated at.
    """

    def __init__(self, value: TaskMapValue) -> None:
        self.value = value
        self.output_dim = value.y.shape[1]
        self.batch_size = value.y.shape[0]
        self.input_dim = value.J.shape[2]

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> TaskMapValue:
        """Returns the stored value (see :class:`TaskMap`)."""
        return self.value
