"""Tests of the posture, damping and generic GDS leaves, and the shared leaf test helpers.

The helpers (:func:`batched_resolve`, :func:`integrate_alone`, :func:`assert_rel_close`)
are imported by ``test_leaves_collision.py`` and ``test_leaves_joint_limits.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rmp_drake.core.gds import gds_rmp
from rmp_drake.core.leaves.collision import D3CollisionRmp
from rmp_drake.core.leaves.generic import GdsLeafRmp
from rmp_drake.core.leaves.joint_limits import JointLimitRmp
from rmp_drake.core.leaves.posture import DampingRmp, PostureRmp
from rmp_drake.core.rmp import RESOLVE_RCOND, Rmp, resolve

SETTINGS = settings(max_examples=50, deadline=None)
seeds = st.integers(min_value=0, max_value=2**32 - 1)


# ---------------------------------------------------------------------------------------
# Shared helpers
# ---------------------------------------------------------------------------------------


def assert_rel_close(actual: np.ndarray, expected: np.ndarray, rtol: float = 1e-6) -> None:
    """Elementwise ``|a − b| ≤ rtol · max(|a|, |b|)`` (exact zeros must match exactly)."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    assert actual.shape == expected.shape
    scale = np.maximum(np.abs(actual), np.abs(expected))
    bad = np.abs(actual - expected) > rtol * scale
    assert not np.any(bad), f"mismatch: {actual[bad]} vs {expected[bad]}"


def gds_reference(leaf, x: np.ndarray, xd: np.ndarray) -> Rmp:
    """The natural form from the generic helper on each instance's own ``gds(k)``."""
    specs = [leaf.gds(k) for k in range(x.shape[0])]
    return Rmp.concatenate(
        [
            gds_rmp(s.G, s.B, xk, xdk, s.Phi, s.grad_Phi)
            for s, xk, xdk in zip(specs, x, xd, strict=True)
        ]
    )


def batched_resolve(rmp: Rmp) -> np.ndarray:
    """:func:`rmp_drake.core.rmp.resolve` for every instance at once (same cut-off rule)."""
    M = 0.5 * (rmp.M + rmp.M.transpose(0, 2, 1))
    lam, V = np.linalg.eigh(M)
    largest = np.max(np.abs(lam), axis=1, keepdims=True)
    keep = (np.abs(lam) > RESOLVE_RCOND * largest) & (largest > 0)
    coeff = np.where(keep, np.einsum("kji,kj->ki", V, rmp.f) / np.where(keep, lam, 1.0), 0.0)
    return np.einsum("kij,kj->ki", V, coeff)


def _rk4(leaf, x, v, h):
    """One classic RK4 step of ``ẍ = resolve(leaf(x, ẋ))`` with per-instance steps ``h``."""

    def acc(x, v):
        return batched_resolve(leaf(x, v))

    k1x, k1v = v, acc(x, v)
    k2x, k2v = v + h / 2 * k1v, acc(x + h / 2 * k1x, v + h / 2 * k1v)
    k3x, k3v = v + h / 2 * k2v, acc(x + h / 2 * k2x, v + h / 2 * k2v)
    k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v)
    return (
        x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x),
        v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v),
    )


@dataclass
class EnergyRun:
    """Result of :func:`integrate_alone`."""

    #: Largest ``ΔV − bound`` over all accepted steps (``≤ 0``: V never rose beyond it).
    excess: float
    #: Smallest value of each coordinate over each trajectory, shape ``(K, m)``.
    x_min: np.ndarray
    #: Number of instances that did not reach the horizon (should be 0).
    unfinished: int
    #: Final states.
    x: np.ndarray
    xd: np.ndarray


def integrate_alone(
    leaf,
    x,
    xd,
    T,
    done=None,
    events=None,
    tol=1e-8,
    vtol=1e-6,
    h0=1e-3,
    h_max=0.05,
    max_iter=5000,
) -> EnergyRun:
    """Integrates each instance of ``leaf`` alone, ``ẍ = resolve([f, M])``, and checks V.

    Adaptive RK4 with step doubling, every instance with its own step: ``y_f`` is one
    step ``h``, ``y_h`` two steps ``h/2``. A step is accepted when ``|x_h − x_f|``,
    ``|ẋ_h − ẋ_f|`` and ``|V(y_h) − V(y_f)|`` are within ``tol``, ``vtol`` and ``tol``
    (relative to ``1 + |·|``); then ``y_h`` is kept and the energy check is made.

    Tolerance of the energy check: the exact flow has ``V̇ = −ẋᵀBẋ ≤ 0``
    (Proposition 1), so any rise of ``V`` over a step is integration error. For RK4 in
    its asymptotic regime the error of ``y_h`` is ``≈ (y_h − y_f)/15`` (Richardson); the
    bound allows the whole ``|y_h − y_f|`` (i.e. only assumes the doubled step is
    first-order accurate, which also covers steps across the C¹ kinks of the leaves'
    gates and clamps), mapped to ``V`` without cancellation:
    ``bound = Σ_i |∂V/∂y_i| |y_h − y_f|_i + 1e-13 (1 + |V|)``, the last term for
    rounding in evaluating ``V``; ``∂V/∂y`` by central differences.

    Where the leaf's force jumps (``events``: the joint limits, where ``ξ_A`` drops to 0)
    RK4 is only first-order and step doubling estimates nothing. Crossings are located
    (a step that would cross is retried up to just before the surface, secant estimate,
    until the crossing step is ≤ 1e-12), and the crossing step gets the first-order
    allowance ``|∂V/∂ẋ| h |Δẍ| + |∂V/∂x| h² |Δẍ|``: every RK4 stage's acceleration is
    off by at most the jump ``|Δẍ|`` (estimated as the change of ``ẍ`` over the step)
    and the stage weights sum to 1.

    Args:
        leaf: A leaf with ``__call__`` and ``energy`` (vectorized over instances).
        x: Initial positions, ``(K, m)``.
        xd: Initial velocities, ``(K, m)``.
        T: Horizon.
        done: Optional ``(x, ẋ) -> (K,) bool``: instances to stop early.
        events: Optional ``x -> (K, E)``: surfaces (zeros) where the force is discontinuous.
        tol: Position/energy tolerance; ``vtol``: velocity tolerance.
        h0: Initial step; ``h_max``: largest step.
        max_iter: Iteration cap.
    """
    x, xd = np.array(x, float), np.array(xd, float)
    K, m = x.shape
    t, h = np.zeros(K), np.full(K, h0)
    V = leaf.energy(x, xd)
    excess, x_min = -np.inf, x.copy()
    active = np.ones(K, bool)
    for _ in range(max_iter):
        if not active.any():
            break
        step = np.where(active, np.minimum(h, T - t), 0.0)[:, None]
        xf, vf = _rk4(leaf, x, xd, step)
        xh, vh = _rk4(leaf, *_rk4(leaf, x, xd, step / 2), step / 2)
        Vf, Vh = leaf.energy(xf, vf), leaf.energy(xh, vh)
        err = np.max(np.abs(xh - xf) / (tol * (1 + np.abs(x) + np.abs(xd))), axis=1)
        err = np.maximum(err, np.max(np.abs(vh - vf) / (vtol * (1 + np.abs(xd))), axis=1))
        err = np.maximum(err, np.abs(Vh - Vf) / (tol * (1 + np.abs(V))))
        accept = active & (err <= 1.0)
        shorten = np.full(K, np.inf)  # the step a refused crossing is retried with
        crossing = np.zeros(K, bool)
        if events is not None:
            g0, g1 = events(x), events(xh)
            crosses = np.sign(g0) != np.sign(g1)
            crossing = crosses.any(axis=1)
            theta = np.min(np.where(crosses, g0 / np.where(crosses, g0 - g1, 1.0), 1.0), axis=1)
            refuse = accept & crossing & (step[:, 0] > 1e-12)
            accept &= ~refuse
            shorten = np.where(refuse, np.maximum(theta * (1 - 1e-3), 1e-3) * step[:, 0], shorten)
            # The jump of the acceleration across the surface, for the crossing allowance.
            jump = np.abs(batched_resolve(leaf(xh, vh)) - batched_resolve(leaf(x, xd)))
        bound = 1e-13 * (1 + np.abs(V))
        for i in range(m):  # |∂V/∂y_i| |Δy_i| for positions and velocities
            e = np.zeros_like(x)
            e[:, i] = 1e-6 * (1 + np.abs(xh[:, i]))
            gx = (leaf.energy(xh + e, vh) - leaf.energy(xh - e, vh)) / (2 * e[:, i])
            bound += np.abs(gx) * np.abs(xh - xf)[:, i]
            e[:, i] = 1e-6 * (1 + np.abs(vh[:, i]))
            gv = (leaf.energy(xh, vh + e) - leaf.energy(xh, vh - e)) / (2 * e[:, i])
            bound += np.abs(gv) * np.abs(vh - vf)[:, i]
            if events is not None:  # first-order error of a step across a force jump
                h_i = step[:, 0]
                allowance = (np.abs(gv) * h_i + np.abs(gx) * h_i**2) * jump[:, i]
                bound += np.where(crossing, allowance, 0.0)
        if accept.any():
            excess = max(excess, float(np.max((Vh - V - bound)[accept])))
        x, xd = np.where(accept[:, None], xh, x), np.where(accept[:, None], vh, xd)
        V, t = np.where(accept, Vh, V), np.where(accept, t + step[:, 0], t)
        x_min = np.minimum(x_min, x)
        grow = np.clip(0.9 * np.maximum(err, 1e-10) ** -0.2, 0.2, 4.0)
        h = np.where(active, np.minimum(np.minimum(h_max, step[:, 0] * grow), shorten), h)
        active = t < T * (1 - 1e-12)
        if done is not None:
            active &= ~done(x, xd)
    return EnergyRun(excess, x_min, int(active.sum()), x, xd)


# ---------------------------------------------------------------------------------------
# Posture and damping
# ---------------------------------------------------------------------------------------


def _posture(rng, n, K=None):
    shape = (n,) if K is None else (K, n)
    gains = () if K is None else (K,)
    return PostureRmp(
        q0=rng.normal(size=shape),
        gain=rng.uniform(0.0, 3.0, gains),
        damping=rng.uniform(0.0, 3.0, gains),
        weight=rng.uniform(0.05, 2.0, gains),
    )


def _damping(rng, n, K=None):
    L = rng.normal(size=(n, n))
    L[:, 0] = 0.0  # a singular B ⪰ 0
    return DampingRmp(L @ L.T, damping=rng.uniform(0.0, 3.0, () if K is None else (K,)))


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4), K=st.integers(1, 5), batched=st.booleans())
def test_posture_and_damping_match_their_gds(seed, n, K, batched):
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(K, n)), rng.normal(size=(K, n)) * 3
    for leaf in (
        _posture(rng, n, K if batched else None),
        _damping(rng, n, K if batched else None),
    ):
        rmp, ref = leaf(x, xd), gds_reference(leaf, x, xd)
        assert_rel_close(rmp.f, ref.f)
        assert_rel_close(rmp.M, ref.M)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4))
def test_posture_is_the_papers_policy_and_damping_is_minus_gamma_b_xdot(seed, n):
    rng = np.random.default_rng(seed)
    q0, x, xd = rng.normal(size=(3, 1, n))
    leaf = PostureRmp(q0[0], gain=2.0, damping=0.5, weight=0.1)
    rmp = leaf(x, xd)
    # Canonical form (f_C, λ_C I): the natural form is [λ_C f_C, λ_C I] ...
    f_C = 2.0 * (q0 - x) - 0.5 * xd
    np.testing.assert_allclose(rmp.f, 0.1 * f_C, rtol=1e-14)
    np.testing.assert_array_equal(rmp.M[0], 0.1 * np.eye(n))
    # ... so alone the posture leaf resolves to f_C whatever its priority λ_C.
    np.testing.assert_allclose(resolve(rmp.f[0], rmp.M[0]), f_C[0], rtol=1e-12)
    B = np.diag(rng.uniform(0.1, 2.0, n))
    damping = DampingRmp(np.diag(B), damping=1.5)(x, xd)
    np.testing.assert_allclose(damping.f, -1.5 * xd @ B, rtol=1e-14)
    np.testing.assert_array_equal(damping.M[0], B)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4))
def test_posture_and_damping_theorem2(seed, n):
    # Constant metrics: Ξ = 0, so M = G ⪰ 0 (Theorem 2 with D = 0).
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(6, n)), rng.normal(size=(6, n))
    for leaf in (_posture(rng, n), _damping(rng, n)):
        rmp = leaf(x, xd)
        for k in range(6):
            np.testing.assert_array_equal(rmp.M[k], leaf.gds(k).G(x[k], xd[k]))
            assert np.min(np.linalg.eigvalsh(rmp.M[k])) >= -1e-12 * np.max(np.abs(rmp.M[k]))


def test_posture_and_damping_energy_never_increases():
    rng = np.random.default_rng(7)
    x, xd = rng.uniform(-2, 2, (100, 3)), rng.uniform(-2, 2, (100, 3))
    for leaf in (
        PostureRmp(np.array([0.3, -0.2, 1.0]), gain=1.0, damping=0.3, weight=0.5),
        _damping(rng, 3),
    ):
        run = integrate_alone(leaf, x, xd, T=3.0)
        assert run.unfinished == 0
        assert run.excess <= 0.0, run.excess
    # The posture converges to q₀ (Corollary 2: G, B ≻ 0).
    run = integrate_alone(PostureRmp(np.zeros(3), gain=4.0, damping=4.0, weight=1.0), x, xd, T=8.0)
    assert np.max(np.abs(run.x)) < 1e-2


def test_batched_resolve_matches_core_resolve():
    rng = np.random.default_rng(3)
    L = rng.normal(size=(20, 3, 3))
    L[:10, :, 0] = 0.0
    rmp = Rmp(rng.normal(size=(20, 3)), L @ L.transpose(0, 2, 1))
    expected = np.stack([resolve(f, M) for f, M in zip(rmp.f, rmp.M, strict=True)])
    np.testing.assert_allclose(batched_resolve(rmp), expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(batched_resolve(Rmp(np.ones((1, 2)), np.zeros((1, 2, 2)))), 0)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 4), K=st.integers(1, 6))
def test_posture_and_damping_vectorized_equals_single(seed, n, K):
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(K, n)), rng.normal(size=(K, n))
    q0 = rng.normal(size=(K, n))
    gains = rng.uniform(0.0, 2.0, (3, K))
    batch = PostureRmp(q0, gain=gains[0], damping=gains[1], weight=gains[2] + 0.1)(x, xd)
    B = np.diag(rng.uniform(0.0, 2.0, n))
    damping = DampingRmp(B, damping=gains[0])(x, xd)
    for k in range(K):
        one = PostureRmp(q0[k], gain=gains[0, k], damping=gains[1, k], weight=gains[2, k] + 0.1)(
            x[k], xd[k]
        )
        np.testing.assert_array_equal(one.f[0], batch.f[k])
        np.testing.assert_array_equal(one.M[0], batch.M[k])
        one = DampingRmp(B, damping=gains[0, k])(x[k : k + 1], xd[k : k + 1])
        np.testing.assert_array_equal(one.f[0], damping.f[k])
        np.testing.assert_array_equal(one.M[0], damping.M[k])


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: PostureRmp(np.zeros(2), gain=-1.0), "gain"),
        (lambda: PostureRmp(np.zeros(2), damping=-0.1), "damping"),
        (lambda: PostureRmp(np.zeros(2), weight=0.0), "weight"),
        (lambda: PostureRmp(np.zeros((2, 2, 2))), "q0"),
        (lambda: PostureRmp(np.array([0.0, np.nan])), "q0"),
        (lambda: PostureRmp(np.zeros((3, 2)), gain=np.ones(2)), "K"),
        (lambda: DampingRmp(np.array([1.0, -1.0])), "weight"),
        (lambda: DampingRmp(np.array([[1.0, 2.0], [2.0, 1.0]])), "weight"),
        (lambda: DampingRmp(np.array([[1.0, 0.5], [0.0, 1.0]])), "weight"),
        (lambda: DampingRmp(np.ones((2, 3))), "weight"),
        (lambda: DampingRmp(np.eye(2), damping=-1.0), "damping"),
        (lambda: GdsLeafRmp(0, G=lambda x, xd: np.eye(1)), "dim"),
        (lambda: GdsLeafRmp(1, G="not a function"), "G"),
        (lambda: GdsLeafRmp(1, G=lambda x, xd: np.eye(1), B=3.0), "B"),
        (lambda: GdsLeafRmp(1, G=lambda x, xd: np.eye(1), method="forward"), "method"),
    ],
)
def test_bad_parameters_raise(make, name):
    with pytest.raises(ValueError, match=name):
        make()


@pytest.mark.parametrize(
    "leaf",
    [
        PostureRmp(np.zeros(2)),
        DampingRmp(np.ones(2)),
        GdsLeafRmp(2, G=lambda x, xd: np.eye(2)),
    ],
)
def test_bad_input_raises(leaf):
    good = np.zeros((3, 2))
    with pytest.raises(ValueError, match="non-finite"):
        leaf(np.array([[0.0, np.inf]] * 3), good)
    with pytest.raises(ValueError, match="non-finite"):
        leaf(good, np.array([[np.nan, 0.0]] * 3))
    with pytest.raises(ValueError, match="shape"):
        leaf(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="K"):
        PostureRmp(np.zeros((2, 2)))(good, good)  # K = 2 instances, 3 given


# ---------------------------------------------------------------------------------------
# Generic GDS leaf
# ---------------------------------------------------------------------------------------


def _theorem2_metric(x, xd):
    """A 2-D metric ``R(x) + Lᵀ D(x, ẏ) L`` of Theorem 2's form (complex-safe)."""
    R = np.diag([1.0 + x[0] ** 2, 1.0 + np.exp(-(x[1] ** 2))])
    L = np.array([[1.0, 0.5], [0.0, 1.0]])
    y_dot = L @ xd
    d = (1.0 + x[0] ** 2) * (1.0 - np.exp(-(y_dot**2)))  # ẏ_i ∂d_i/∂ẏ_i ≥ 0
    return R + L.T @ (d[:, None] * L)


def _theorem2_potential(x):
    return 0.5 * (x[0] ** 2 + 2.0 * x[1] ** 2) + 0.1 * x[0] * x[1] ** 2


class _UserLeaf(GdsLeafRmp):
    """The generic leaf plus the energy method the integrator needs."""

    def energy(self, x, xd):
        spec = self.gds()
        return np.array(
            [0.5 * v @ spec.G(p, v) @ v + spec.Phi(p) for p, v in zip(x, xd, strict=True)]
        )


def test_generic_leaf_reproduces_closed_form_leaves():
    # A leaf written only as a GDS gives the closed-form leaf's RMP: the path users take.
    rng = np.random.default_rng(11)
    for leaf, lo, hi in (
        (D3CollisionRmp(damping=0.5), 1e-3, 0.6),
        (JointLimitRmp(-1.0, 1.0, q0=0.3, damping=0.5), -1.1, 1.1),
    ):
        spec = leaf.gds()
        user = GdsLeafRmp(1, G=spec.G, Phi=spec.Phi, B=spec.B)
        x, xd = rng.uniform(lo, hi, (20, 1)), rng.uniform(-2, 2, (20, 1))
        rmp, expected = user(x, xd), leaf(x, xd)
        assert_rel_close(rmp.f, expected.f)
        assert_rel_close(rmp.M, expected.M)
        assert user.gds(5).G is spec.G


@SETTINGS
@given(seed=seeds)
def test_generic_leaf_theorem2_and_gradient_path(seed):
    rng = np.random.default_rng(seed)
    x, xd = rng.normal(size=(4, 2)), rng.normal(size=(4, 2)) * 2
    leaf = GdsLeafRmp(2, G=_theorem2_metric, Phi=_theorem2_potential, B=lambda x, xd: np.eye(2))
    rmp = leaf(x, xd)
    for k in range(4):
        Xi = rmp.M[k] - np.real(_theorem2_metric(x[k], xd[k]))
        assert np.min(np.linalg.eigvalsh(0.5 * (Xi + Xi.T))) >= -1e-12  # Ξ ⪰ 0 (Theorem 2)
        assert np.min(np.linalg.eigvalsh(rmp.M[k])) > 0.0
    # grad_Phi instead of Phi, and central differences, give the same RMP.
    grad = lambda x: np.array([x[0] + 0.1 * x[1] ** 2, 2.0 * x[1] + 0.2 * x[0] * x[1]])  # noqa: E731
    by_grad = GdsLeafRmp(2, G=_theorem2_metric, grad_Phi=grad, B=lambda x, xd: np.eye(2))(x, xd)
    assert_rel_close(by_grad.f, rmp.f, rtol=1e-12)
    central = GdsLeafRmp(
        2, G=_theorem2_metric, Phi=_theorem2_potential, B=lambda x, xd: np.eye(2), method="central"
    )(x, xd)
    np.testing.assert_allclose(central.f, rmp.f, rtol=1e-6, atol=1e-7)


def test_generic_leaf_energy_never_increases():
    rng = np.random.default_rng(5)
    leaf = _UserLeaf(
        2, G=_theorem2_metric, Phi=_theorem2_potential, B=lambda x, xd: 0.2 * np.eye(2)
    )
    x, xd = rng.uniform(-1, 1, (100, 2)), rng.uniform(-1, 1, (100, 2))
    # The generic leaf is the slow path (a Python loop per instance): looser tolerances,
    # larger steps (the energy bound follows the step-doubling estimate either way).
    run = integrate_alone(leaf, x, xd, T=1.0, tol=1e-6, vtol=1e-4, h0=0.05, h_max=0.25)
    assert run.unfinished == 0
    assert run.excess <= 0.0, run.excess


def test_generic_leaf_defaults_and_bad_user_functions():
    leaf = GdsLeafRmp(1, G=lambda x, xd: np.eye(1))  # Φ = 0, B = 0: a free particle
    rmp = leaf(np.array([[0.5]]), np.array([[2.0]]))
    np.testing.assert_array_equal(rmp.f, 0.0)
    np.testing.assert_array_equal(rmp.M, np.eye(1)[None])
    empty = leaf(np.zeros((0, 1)), np.zeros((0, 1)))
    assert empty.f.shape == (0, 1) and empty.M.shape == (0, 1, 1)
    singular = GdsLeafRmp(1, G=lambda x, xd: np.reshape(1.0 / x[0], (1, 1)))
    with np.errstate(divide="ignore", invalid="ignore"), pytest.raises(ValueError, match="non-f"):
        singular(np.array([[0.0]]), np.array([[1.0]]))
