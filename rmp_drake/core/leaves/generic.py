"""A leaf from a user-supplied GDS, and the parameter/state checks the shipped leaves share.

:class:`GdsLeafRmp` is how a user writes a new leaf without deriving curvature terms by
hand: give the metric ``G(x, ẋ)``, the potential ``Φ`` (or its gradient) and the damping
``B`` as plain (complex-safe) functions, and the leaf evaluates the natural form

    f = −∇Φ − B ẋ − ξ_G,      M = G + Ξ_G                                  (docs/math.md §2, eq. 5)

through :func:`rmp_drake.core.gds.gds_rmp`, one instance at a time. That is the slow,
general path (``2m + 1`` evaluations of ``G`` per instance, a Python loop over the ``K``
instances); the shipped leaves (collision, joint limits, posture) use vectorized closed
forms, which their tests check against numerical derivatives of their own ``gds(k)``.

The helper functions below (:func:`leaf_parameter`, :func:`common_batch_size`,
:func:`check_state`, :func:`check_instance`, :func:`instance_value`) implement the
parameter and input validation every leaf of this package performs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rmp_drake.core.derivatives import check_method
from rmp_drake.core.gds import gds_rmp
from rmp_drake.core.leaves.base import (
    GdsSpec,
    LeafRmp,
)
from rmp_drake.core.rmp import (
    Rmp,
    check_finite,
)


def leaf_parameter(
    owner: str,
    name: str,
    value: float | np.ndarray,
    *,
    minimum: float | None = None,
    strict: bool = False,
    item_ndim: int = 0,
) -> np.ndarray:
    """Validates one leaf parameter: a value per instance, or one value for all.

    Args:
        owner: The leaf's class name, for the error message.
        name: The parameter's name, for the error message.
        value: The value: shape ``item`` (shared) or ``(K,) + item`` (per instance).
        minimum: Lower bound, or ``None``.
        strict: Whether the bound is strict (``value > minimum``).
        item_ndim: Number of dimensions of one instance's value (0: a scalar).

    Returns:
        The value as a float array of ``item_ndim`` or ``item_ndim + 1`` dimensions.

    Raises:
        ValueError: naming ``name`` if the value is non-finite, has the wrong number of
            dimensions, or violates the bound.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{owner}: {name} must be numeric; got {value!r}") from error
    if array.ndim not in (item_ndim, item_ndim + 1):
        raise ValueError(
            f"{owner}: {name} must have {item_ndim} or {item_ndim + 1} dimensions "
            f"(shared or per instance); got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{owner}: {name} must be finite; got {array}")
    if minimum is not None:
        bad = array <= minimum if strict else array < minimum
        if np.any(bad):
            relation = ">" if strict else "≥"
            raise ValueError(f"{owner}: {name} must be {relation} {minimum}; got {array}")
    return array


def common_batch_size(owner: str, item_ndims: dict[str, int], **params: np.ndarray) -> int | None:
    """The number ``K`` of instances the per-instance parameters describe.

    Args:
        owner: The leaf's class name, for the error message.
        item_ndims: Per-parameter number of dimensions of one instance's value
            (parameters not listed are scalars per instance).
        **params: The validated parameters (see :func:`leaf_parameter`).

    Returns:
        ``K``, or ``None`` when every parameter is shared by all instances.

    Raises:
        ValueError: naming the parameters whose leading lengths disagree.
    """
    sizes = {
        name: array.shape[0]
        for name, array in params.items()
        if array.ndim == item_ndims.get(name, 0) + 1
    }
    if len(set(sizes.values())) > 1:
        raise ValueError(f"{owner}: per-instance parameters disagree on K: {sizes}")
    return next(iter(sizes.values()), None)


def instance_value(array: np.ndarray, k: int, item_ndim: int = 0) -> np.ndarray:
    """Instance ``k``'s value of a parameter from :func:`leaf_parameter`."""
    return array[k] if array.ndim == item_ndim + 1 else array


def check_instance(owner: str, k: int, batch_size: int | None) -> int:
    """Returns ``k`` after checking it indexes an instance (any ``k ≥ 0`` if shared).

    Raises:
        ValueError: if ``k`` is out of range.
    """
    if k < 0 or (batch_size is not None and k >= batch_size):
        raise ValueError(f"{owner}: instance k={k} out of range (batch size {batch_size})")
    return int(k)


def check_state(
    owner: str, x: np.ndarray, xd: np.ndarray, dim: int, batch_size: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """Validates a leaf's input state.

    Args:
        owner: The leaf's class name, for the error message.
        x: Positions, shape ``(K, dim)`` (or ``(dim,)`` for one instance).
        xd: Velocities, same shape as ``x``.
        dim: The task-space dimension.
        batch_size: The leaf's ``K``, or ``None`` for any.

    Returns:
        ``(x, xd)`` as float arrays of shape ``(K, dim)``.

    Raises:
        ValueError: on a non-finite entry or a wrong shape.
    """
    x = check_finite(f"{owner}: x", x)
    xd = check_finite(f"{owner}: xd", xd)
    if x.ndim == 1 and xd.ndim == 1:  # one instance, unbatched
        x, xd = x[None], xd[None]
    if x.ndim != 2 or x.shape[1] != dim or xd.shape != x.shape:
        raise ValueError(f"{owner}: x and xd must have shape (K, {dim}); got {x.shape}, {xd.shape}")
    if batch_size is not None and x.shape[0] != batch_size:
        raise ValueError(f"{owner}: expected K={batch_size} instances; got {x.shape[0]}")
    return x, xd


class GdsLeafRmp(LeafRmp):
    """A leaf from a user-supplied GDS ``(G, B, Φ)``: curvature terms found numerically.

    The natural form is ``[−∇Φ − Bẋ − ξ_G, G + Ξ_G]`` (docs/math.md §2) with ``ξ_G`` and ``Ξ_G``
    from :func:`rmp_drake.core.gds.curvature_terms`. Every instance uses the same
    functions; the ``K`` instances are evaluated in a Python loop (the slow, general
    path: ``2·dim + 1`` evaluations of ``G`` each). With the default complex-step
    method the functions must be complex-safe (``np.exp``, products, powers,
    ``np.where(np.real(v) < c, …)``; no ``abs``/``np.maximum`` on data); use
    ``method="central"`` otherwise (about 1e-10 relative accuracy).

    Example::

        leaf = GdsLeafRmp(
            dim=1,
            G=lambda x, xd: np.reshape(1.0 + x[0] ** 2, (1, 1)),
            Phi=lambda x: 0.5 * x[0] ** 2,
            B=lambda x, xd: np.eye(1),
        )
        rmp = leaf(np.array([[0.3]]), np.array([[-1.0]]))

    Args:
        dim: Task-space dimension ``m``.
        G: Metric ``(x, ẋ) -> (m, m)``, symmetric ``⪰ 0``.
        Phi: Potential ``x -> float``; ``None`` with ``grad_Phi`` given, or for ``Φ = 0``.
        grad_Phi: Potential gradient ``x -> (m,)`` (used instead of differentiating ``Phi``).
        B: Damping ``(x, ẋ) -> (m, m)``, ``⪰ 0``; ``None`` for no damping.
        method: ``"complex_step"`` (default) or ``"central"``.

    Raises:
        ValueError: if ``dim < 1``, a function is not callable, or ``method`` is unknown.
    """

    def __init__(
        self,
        dim: int,
        G: Callable[[np.ndarray, np.ndarray], np.ndarray],
        Phi: Callable[[np.ndarray], float] | None = None,
        grad_Phi: Callable[[np.ndarray], np.ndarray] | None = None,
        B: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        method: str = "complex_step",
    ) -> None:
        if isinstance(dim, bool) or not isinstance(dim, int | np.integer) or dim < 1:
            raise ValueError(f"GdsLeafRmp: dim must be a positive integer; got {dim!r}")
        for name, fn in (("G", G), ("Phi", Phi), ("grad_Phi", grad_Phi), ("B", B)):
            if fn is not None and not callable(fn):
                raise ValueError(f"GdsLeafRmp: {name} must be callable; got {fn!r}")
        if G is None:
            raise ValueError("GdsLeafRmp: G (the metric) is required")
        check_method(method)
        self.dim = int(dim)
        self.method = method
        zero = np.zeros((self.dim, self.dim))
        self._spec = GdsSpec(
            G=G,
            B=B if B is not None else (lambda x, xd: zero),
            Phi=Phi if (Phi is not None or grad_Phi is not None) else (lambda x: 0.0 * x[0]),
            grad_Phi=grad_Phi,
        )

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−∇Φ − Bẋ − ξ_G, G + Ξ_G]`` of the ``K`` instances.

        Args:
            x: Positions, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.

        Raises:
            ValueError: on non-finite or mis-shaped input, or if the user's functions
                give a non-finite or mis-shaped result.
        """
        x, xd = check_state("GdsLeafRmp", x, xd, self.dim, None)
        s = self._spec
        if x.shape[0] == 0:
            return Rmp(np.zeros((0, self.dim)), np.zeros((0, self.dim, self.dim)))
        # The slow, general path: one numerical GDS evaluation per instance.
        rmps = [
            gds_rmp(s.G, s.B, xk, xdk, s.Phi, s.grad_Phi, self.method)
            for xk, xdk in zip(x, xd, strict=True)
        ]
        rmp = Rmp.concatenate(rmps)
        check_finite("GdsLeafRmp: f", rmp.f)
        check_finite("GdsLeafRmp: M", rmp.M)
        if rmp.f.shape != x.shape:
            raise ValueError(f"GdsLeafRmp: the GDS gives f of shape {rmp.f.shape}, not {x.shape}")
        return rmp

    def gds(self, k: int = 0) -> GdsSpec:
        """The user's GDS (the same for every instance ``k``)."""
        check_instance("GdsLeafRmp", k, None)
        return self._spec
