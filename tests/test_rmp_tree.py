"""RMP algebra and the RMP-tree: forms, pullback with J̇ẋ, resolve, batching, Lemma 7,
and coordinate invariance (docs/math.md §1, §5.4)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from random_systems import RandomMap, dims, random_state, seeds

from rmp_drake.core import (
    AffineMap,
    CallableMap,
    Rmp,
    RmpRoot,
    SphereDistanceMap,
    TargetOffsetMap,
    TaskMapValue,
    pullback,
    resolve,
)

SETTINGS = settings(max_examples=40, deadline=None)


def random_spd(rng, m, K=None):
    shape = (m, m) if K is None else (K, m, m)
    A = rng.normal(size=shape)
    return np.matmul(np.swapaxes(A, -1, -2), A) + 0.1 * np.eye(m)


class ConstantPolicy:
    """A leaf with fixed ``[f, M]`` (for algebra tests)."""

    def __init__(self, f, M) -> None:
        self.rmp = Rmp(f, M)

    def __call__(self, x, xd):
        return self.rmp


class NonlinearPolicy:
    """A vectorized state-dependent leaf: ``f = −W tanh(x) − c ẋ``, ``M = diag(1 + x²)``."""

    def __init__(self, rng, m) -> None:
        self.W = rng.normal(size=(m, m))
        self.c = rng.uniform(0.5, 2.0)

    def __call__(self, x, xd):
        f = -np.tanh(x) @ self.W.T - self.c * xd
        M = np.einsum("ki,ij->kij", 1.0 + x**2, np.eye(x.shape[1]))
        return Rmp(f, M)


def test_core_does_not_import_drake():
    code = "import sys, rmp_drake.core; print('pydrake' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@SETTINGS
@given(seeds, dims, st.integers(1, 5))
def test_natural_canonical_round_trip(seed, m, K):
    rng = np.random.default_rng(seed)
    a, M = rng.normal(size=(K, m)), random_spd(rng, m, K)
    rmp = Rmp.from_canonical(a, M)
    assert np.allclose(rmp.f, np.einsum("kij,kj->ki", M, a))
    a_back, M_back = rmp.to_canonical()
    assert np.allclose(a_back, a, atol=1e-8 * max(1, np.abs(a).max()))
    assert M_back is rmp.M


def test_rmp_shapes_are_checked():
    with pytest.raises(ValueError, match="shape"):
        Rmp(np.zeros((2, 3)), np.zeros((2, 3, 2)))


def test_resolve_singular_metric_gives_minimum_norm_solution():
    # Rank-1 metric: only the first direction is weighted.
    M = np.diag([2.0, 0.0, 0.0])
    assert np.array_equal(resolve(np.array([4.0, 0.0, 0.0]), M), [2.0, 0.0, 0.0])
    # Zero metric: no RMP is active, q̈ = 0 rather than NaN.
    assert np.array_equal(resolve(np.ones(3), np.zeros((3, 3))), np.zeros(3))


def test_resolve_ill_conditioned_metric_is_finite_and_matches_pinv():
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    M = Q @ np.diag([1.0, 1e-3, 1e-9, 1e-14, 1e-20]) @ Q.T
    f = rng.normal(size=5)
    a = resolve(f, M)
    assert np.all(np.isfinite(a))
    # Eigenvalues ≤ 1e-12 · max are cut: the result equals pinv with that cut-off.
    assert np.allclose(a, np.linalg.pinv(M, rcond=1e-12, hermitian=True) @ f, rtol=1e-6)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_resolve_rejects_non_finite_input(bad):
    with pytest.raises(ValueError, match="f has a non-finite"):
        resolve(np.array([1.0, bad]), np.eye(2))
    with pytest.raises(ValueError, match="M has a non-finite"):
        resolve(np.ones(2), np.array([[1.0, bad], [0.0, 1.0]]))


def test_root_rejects_non_finite_state():
    root = RmpRoot(2)
    with pytest.raises(ValueError, match="qd has a non-finite"):
        root.solve(np.zeros(2), np.array([0.0, np.nan]))


@SETTINGS
@given(seeds, dims, dims, st.integers(1, 6))
def test_pullback_formula(seed, n, m, K):
    """f = Σ Jᵀ(f_i − M_i J̇ẋ), M = Σ JᵀM_iJ, against an explicit loop."""
    rng = np.random.default_rng(seed)
    f, M = rng.normal(size=(K, m)), random_spd(rng, m, K)
    value = TaskMapValue(
        rng.normal(size=(K, m)), rng.normal(size=(K, m, n)), rng.normal(size=(K, m))
    )
    pulled = pullback(Rmp(f, M), value, 1)
    f_ref = sum(value.J[k].T @ (f[k] - M[k] @ value.Jdot_xdot[k]) for k in range(K))
    M_ref = sum(value.J[k].T @ M[k] @ value.J[k] for k in range(K))
    assert np.allclose(pulled.f[0], f_ref) and np.allclose(pulled.M[0], M_ref)
    per_instance = pullback(Rmp(f, M), value, K)
    assert np.allclose(per_instance.f.sum(0), f_ref) and np.allclose(per_instance.M.sum(0), M_ref)


@SETTINGS
@given(seeds, dims, dims)
def test_resolved_root_reproduces_leaf_policy_with_jdot_term(seed, n, m):
    """With a single full-rank leaf (m = n) the root acceleration maps to the leaf's
    desired acceleration exactly: J q̈ + J̇q̇ = a_leaf. Without J̇ẋ it would not."""
    rng = np.random.default_rng(seed)
    psi = RandomMap(rng, n, n)
    a_leaf, M_leaf = rng.normal(size=n), random_spd(rng, n)
    root = RmpRoot(n)
    root.add_child("leaf", psi.task_map(), ConstantPolicy(M_leaf @ a_leaf, M_leaf))
    q, qd = random_state(rng, n)
    J = psi.jacobian(q)
    if np.linalg.cond(J) > 1e6:
        return
    qdd = root.solve(q, qd).qdd
    assert np.allclose(
        J @ qdd + psi.jdot_xdot(q, qd), a_leaf, atol=1e-6 * max(1, np.abs(a_leaf).max())
    )


@SETTINGS
@given(seeds, st.integers(1, 12), dims, dims)
def test_batched_node_equals_separate_nodes(seed, K, n, m):
    """K task spaces as one vectorized node pull back exactly like K separate nodes."""
    rng = np.random.default_rng(seed)
    A, b = rng.normal(size=(K, m, n)), rng.normal(size=(K, m))
    policy = NonlinearPolicy(rng, m)
    batched = RmpRoot(n)
    batched.add_child("all", AffineMap(A, b), policy)
    separate = RmpRoot(n)
    for k in range(K):
        separate.add_child(f"k{k}", AffineMap(A[k], b[k]), policy)
    q, qd = random_state(rng, n)
    one, many = batched.solve(q, qd), separate.solve(q, qd)
    # Same terms summed in a different order: agreement to rounding of the largest entry
    # (an entry may cancel among its K·m terms; 1e-12 of the largest is ~4500 ulps).
    f_tol, M_tol = (1e-12 * max(1.0, np.abs(a).max()) for a in (many.f, many.M))
    assert np.allclose(one.f, many.f, rtol=0, atol=f_tol)
    assert np.allclose(one.M, many.M, rtol=0, atol=M_tol)
    assert np.allclose(one.qdd, many.qdd, rtol=1e-9, atol=1e-9)


@SETTINGS
@given(seeds, st.integers(1, 6), st.integers(2, 3))
def test_sphere_distance_map_derivatives(seed, K, d):
    """SphereDistanceMap's J and J̇ẋ equal numerical derivatives of ‖x − c‖ − r."""
    rng = np.random.default_rng(seed)
    centers, radii = rng.normal(size=(K, d)), rng.uniform(0.1, 0.5, size=K)
    x, xd = rng.normal(size=d) + 3.0, rng.normal(size=d)
    value = SphereDistanceMap(centers, radii)(x[None], xd[None])
    for k in range(K):

        def dist(p, k=k):
            return np.array([np.sqrt(np.sum((p - centers[k]) ** 2)) - radii[k]])

        ref = CallableMap(dist, 1)(x[None], xd[None])
        assert np.allclose(value.y[k], ref.y[0])
        assert np.allclose(value.J[k], ref.J[0], atol=1e-12)
        assert np.allclose(value.Jdot_xdot[k], ref.Jdot_xdot[0], atol=1e-8)


@SETTINGS
@given(seeds, dims, dims, st.sampled_from(["complex_step", "central"]))
def test_callable_map_numerical_derivatives(seed, n, m, method):
    """CallableMap without derivatives: J and J̇ẋ match the exact ones."""
    rng = np.random.default_rng(seed)
    psi = RandomMap(rng, n, m)
    x, xd = random_state(rng, n)
    value = CallableMap(psi, m, method=method)(x[None], xd[None])
    # complex_step J is exact; J̇ẋ uses one central difference (~ε^{2/3} ≈ 4e-11
    # relative); the pure central method's second difference is ~ε^{1/2} ≈ 1e-8.
    tol = 1e-6 if method == "central" else 1e-8
    scale = max(1.0, np.abs(psi.jdot_xdot(x, xd)).max())
    assert np.allclose(value.J[0], psi.jacobian(x), atol=tol * max(1, np.abs(value.J).max()))
    assert np.allclose(value.Jdot_xdot[0], psi.jdot_xdot(x, xd), atol=tol * scale)


@SETTINGS
@given(seeds, st.integers(2, 5), st.integers(1, 3))
def test_lemma7_joint_limit_rmp_is_jacobian_column_scaling(seed, n, num_tasks):
    """Lemma 7: adding [A q̈_l, A], A = λD⁻², gives the metric D⁻¹(ΣJ̃ᵀMJ̃ + λI)D⁻¹
    (J̃ = JD) and the resolved q̈ = D argmin ½Σ‖ẍ̃ − J̃u‖²_M + ½λ‖D⁻¹q̈_l − u‖²."""
    rng = np.random.default_rng(seed)
    D = np.diag(rng.uniform(0.2, 2.0, size=n))
    lam, qdd_l = rng.uniform(0.1, 2.0), rng.normal(size=n)
    A = lam * np.linalg.inv(D @ D)
    root = RmpRoot(n)
    tasks = []
    for i in range(num_tasks):
        m = int(rng.integers(1, n + 1))
        psi, M_i, xdd_i = RandomMap(rng, n, m), random_spd(rng, m), rng.normal(size=m)
        root.add_child(f"task{i}", psi.task_map(), ConstantPolicy(M_i @ xdd_i, M_i))
        tasks.append((psi, M_i, xdd_i))
    root.add_child("limits", AffineMap(np.eye(n)), ConstantPolicy(A @ qdd_l, A))
    q, qd = random_state(rng, n)
    solution = root.solve(q, qd)

    Jt = [psi.jacobian(q) @ D for psi, _, _ in tasks]
    metric = sum(J.T @ M @ J for J, (_, M, _) in zip(Jt, tasks, strict=True)) + lam * np.eye(n)
    Dinv = np.linalg.inv(D)
    assert np.allclose(solution.M, Dinv @ metric @ Dinv, rtol=1e-10, atol=1e-10)

    # The weighted least squares, solved as a stacked square-root system (lstsq), not
    # through the normal equations the tree effectively forms.
    rows, rhs = [], []
    for J, (psi, M, xdd) in zip(Jt, tasks, strict=True):
        S = np.linalg.cholesky(M).T  # ‖v‖²_M = ‖S v‖²
        rows.append(S @ J)
        rhs.append(S @ (xdd - psi.jdot_xdot(q, qd)))
    rows.append(np.sqrt(lam) * np.eye(n))
    rhs.append(np.sqrt(lam) * Dinv @ qdd_l)
    u = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    assert np.allclose(solution.qdd, D @ u, rtol=1e-7, atol=1e-7)


class Triangular:
    """A diffeomorphism ``φ(y) = P T(y)`` with ``T`` lower-triangular nonlinear, and its inverse."""

    def __init__(self, rng, m) -> None:
        self.P = rng.normal(size=(m, m)) + 3 * np.eye(m)
        self.Pinv = np.linalg.inv(self.P)
        self.c = rng.normal(size=m)
        self.m = m

    def T(self, y):
        z = [y[0]]
        for i in range(1, self.m):
            z.append(y[i] + self.c[i] * np.sin(y[i - 1]))
        return np.stack(z)

    def T_inv(self, z):
        y = [z[0]]
        for i in range(1, self.m):
            y.append(z[i] - self.c[i] * np.sin(y[i - 1]))
        return np.stack(y)

    def forward(self, y):
        return self.P @ self.T(y)

    def inverse(self, z):
        return self.T_inv(self.Pinv @ z)


@SETTINGS
@given(seeds, dims, dims)
def test_coordinate_invariance_under_reparameterization(seed, n, m):
    """q̈ is unchanged when a leaf's space y is reparameterized as z = φ(y) and the
    leaf's RMP (on y = φ⁻¹(z)) is pulled back through the extra edge."""
    rng = np.random.default_rng(seed)
    psi, phi = RandomMap(rng, n, m), Triangular(rng, m)
    policy = NonlinearPolicy(rng, m)
    regularizer = ConstantPolicy(np.zeros(n), 0.1 * np.eye(n))  # keeps the root non-singular

    direct = RmpRoot(n)
    direct.add_child("y", psi.task_map(), policy)
    direct.add_child("reg", AffineMap(np.eye(n)), regularizer)

    reparam = RmpRoot(n)
    z = reparam.add_child("z", CallableMap(lambda q: phi.forward(psi(q)), m))
    z.add_child("y", CallableMap(phi.inverse, m), policy)
    reparam.add_child("reg", AffineMap(np.eye(n)), regularizer)

    q, qd = random_state(rng, n)
    a, b = direct.solve(q, qd), reparam.solve(q, qd)
    # The reparameterized tree differentiates numerically (J̇ẋ to ~1e-10 relative).
    assert np.allclose(a.qdd, b.qdd, rtol=1e-6, atol=1e-6 * max(1, np.abs(a.qdd).max()))
    assert np.allclose(a.M, b.M, rtol=1e-8, atol=1e-8)


def test_target_offset_map():
    value = TargetOffsetMap(np.array([1.0, 2.0]))(np.array([[3.0, 5.0]]), np.zeros((1, 2)))
    assert np.array_equal(value.y, [[2.0, 3.0]])
    assert np.array_equal(value.J[0], np.eye(2))


class UnfusedAffineMap(AffineMap):
    """The same map, evaluated on its own: an overridden ``__call__`` is never fused."""

    def __call__(self, x, xd):
        return super().__call__(x, xd)


@SETTINGS
@given(seeds, dims, st.lists(st.sampled_from([1, 2, 3]), min_size=2, max_size=6))
def test_fused_affine_siblings_equal_per_child_evaluation(seed, n, child_dims):
    """Affine siblings of one parent point are evaluated and pulled back as one product
    (docs/math.md §1.3); the result, and every child's state and map value, equal the
    per-child path's to rounding. Children without a policy and a grandchild included."""
    rng = np.random.default_rng(seed)
    specs = [(rng.normal(size=(rng.integers(1, 3), m, n)), rng.normal(size=m)) for m in child_dims]
    policies = [NonlinearPolicy(rng, m) if k != 1 else None for k, m in enumerate(child_dims)]
    grandchild = RandomMap(rng, child_dims[0], 2)
    roots = []
    for map_type in (AffineMap, UnfusedAffineMap):
        root = RmpRoot(n)
        for k, ((A, b), policy) in enumerate(zip(specs, policies, strict=True)):
            node = root.add_child(f"c{k}", map_type(A, np.broadcast_to(b, A.shape[:2])), policy)
            if k == 0:
                node.add_child("g", grandchild.task_map(), NonlinearPolicy(rng, 2))
        roots.append(root)
    # The same policies in both trees (the grandchild's was drawn per tree).
    for k in range(len(child_dims)):
        roots[1].children[k].policy = roots[0].children[k].policy
    roots[1].find("c0/g").policy = roots[0].find("c0/g").policy
    q, qd = random_state(rng, n)
    fused, single = (root.solve(q, qd) for root in roots)
    assert roots[0]._fused is not None and roots[1]._fused is None
    # The same terms in another order: rounding of the largest entry (1e-12 of it).
    f_tol, M_tol = (1e-12 * max(1.0, np.abs(a).max()) for a in (single.f, single.M))
    np.testing.assert_allclose(fused.f, single.f, rtol=0, atol=f_tol)
    np.testing.assert_allclose(fused.M, single.M, rtol=0, atol=M_tol)
    np.testing.assert_allclose(fused.qdd, single.qdd, rtol=1e-9, atol=1e-9)
    for a, b in zip(roots[0].children, roots[1].children, strict=True):
        np.testing.assert_allclose(a.x, b.x, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(a.xd, b.xd, rtol=1e-13, atol=1e-13)
        assert a.map_value.affine and np.array_equal(a.map_value.J, b.map_value.J)


@SETTINGS
@given(seeds, st.integers(1, 20))
def test_rank_bound_skips_only_doomed_cholesky(seed, leaves):
    """With fewer leaf coordinates than root dimensions the root resolves without the
    Cholesky attempt; either way q̈ equals resolve(f, M) of the pulled-back root RMP."""
    rng = np.random.default_rng(seed)
    n = 8
    root = RmpRoot(n)
    for k in range(leaves):
        root.add_child(f"d{k}", AffineMap(rng.normal(size=(1, n))), NonlinearPolicy(rng, 1))
    q, qd = random_state(rng, n)
    solution = root.solve(q, qd)
    np.testing.assert_allclose(
        solution.qdd, resolve(solution.f, solution.M), rtol=1e-10, atol=1e-12
    )
    if leaves < n:  # singular: the minimum-norm solution, in the range of M
        assert np.linalg.matrix_rank(solution.M) <= leaves


def test_affine_map_keeps_the_callers_arrays_writable():
    A, b = np.eye(3), np.ones(3)
    value = AffineMap(A, b)(np.zeros((1, 3)), np.zeros((1, 3)))
    assert A.flags.writeable and b.flags.writeable
    assert not value.J.flags.writeable and value.affine
    assert np.array_equal(value.Jdot_xdot, np.zeros((1, 3)))


@SETTINGS
@given(seeds, st.integers(1, 14), st.floats(0.0, 11.0), st.integers(0, 3))
def test_resolve_fast_path_equals_the_pseudo_inverse(seed, n, log_condition, cut):
    """Whichever path resolve takes (certified Cholesky solve or eigen-decomposition),
    q̈ equals M⁺f with the 1e-12 eigenvalue cut-off to rounding. ``cut`` eigenvalues are
    put below the cut-off (1e-14); the kept ones span κ ≤ 1e11, and a backward-stable
    solve's relative error is ≲ n·eps·κ, so the bound is 50·n·eps·κ."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    eigenvalues = 10.0 ** -rng.uniform(0.0, log_condition, n)
    eigenvalues[0] = 1.0
    cut = min(cut, n - 1)
    eigenvalues[n - cut :] = 1e-14
    M = (Q * eigenvalues) @ Q.T
    f = rng.normal(size=n)
    kept = eigenvalues > 1e-12
    reference = Q[:, kept] @ ((Q[:, kept].T @ f) / eigenvalues[kept])
    kappa = eigenvalues[kept].max() / eigenvalues[kept].min()
    a = resolve(f, M)
    error = np.linalg.norm(a - reference)
    assert error <= 50 * n * np.finfo(float).eps * kappa * np.linalg.norm(reference) + 1e-300
