"""Tests of the axis targets (Fig. 6 frame elements; docs/math.md §5.3 attractors on ax, ay, az).

The axis space is R³ with ``x = a − a_goal`` for unit vectors ``a``, so ``‖x‖ ≤ 2``.
Besides the leaf-level checks (generic helper, Ξ = 0, M ≻ 0, Lyapunov, vectorization,
validation), a rigid body's orientation driven by two axis targets pulled back through
``ȧ = ω × a`` must converge to the goal rotation with ``V`` non-increasing (Theorem 1).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numerics import assert_equal_to_rounding
from test_leaves_attractor import check_against_helper, lyapunov_run

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.axis import (
    AXES,
    AxisTargetRmp,
    AxisTargets,
    axis_targets,
)
from rmp_drake.core.task_map import TaskMapValue
from rmp_drake.core.tree import pullback

SETTINGS = settings(max_examples=60, deadline=None)
seeds = st.integers(0, 2**32 - 1)

DEFAULTS = dict(
    gain=1.0,
    damping=3.0,
    sharpness=2.0,
    weight_goal=10.0,
    weight_far=1.0,
    blend_length=0.5,
    isotropy_length=0.5,
    isotropic_floor=0.1,
    metric="uniform",
)


def cross(u, v):
    """``u × v`` along the last axis (np.cross is slow for small batches)."""
    return np.stack(
        [
            u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
            u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
            u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0],
        ],
        -1,
    )


def skew(v):
    """``[v]×`` for ``v`` of shape ``(..., 3)``: ``[v]× u = v × u``."""
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def rotation(axis, angle):
    """Rodrigues: rotations by ``angle`` about unit ``axis``, batched over the leading axis."""
    axis = np.asarray(axis, float)
    angle = np.asarray(angle, float)[..., None, None]
    K = skew(axis)
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def random_unit(rng, size=None):
    v = rng.normal(size=(3,) if size is None else (size, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_rotation(rng, size=None):
    return rotation(random_unit(rng, size), rng.uniform(0, np.pi, size))


# -- the leaf ----------------------------------------------------------------------------------


def test_defaults_are_a_configured_attractor():
    """AxisTargetRmp is AttractorRmp on R³ with the documented defaults (same output)."""
    leaf = AxisTargetRmp()
    assert isinstance(leaf, AttractorRmp) and leaf.dim == 3 and leaf.metric_name == "uniform"
    ref = AttractorRmp(3, **DEFAULTS)
    x, xd = np.random.default_rng(0).normal(size=(2, 5, 3))
    assert np.array_equal(leaf(x, xd).f, ref(x, xd).f)
    assert np.array_equal(leaf(x, xd).M, ref(x, xd).M)
    with pytest.raises(TypeError):
        AxisTargetRmp(dim=2)


@SETTINGS
@given(
    st.sampled_from(["uniform", "stretch"]),
    seeds,
    st.sampled_from([0.0, 1e-4, 1e-2, 0.5, 1.5, 2.0, np.pi]),
    st.sampled_from([0.0, 1e-3, 1.0, 4.0]),
    st.booleans(),
)
def test_natural_form_matches_gds_helper(metric, seed, angle, omega_scale, tangent):
    """On real axis offsets (‖x‖ ≤ 2, incl. 0 and ~1e-4): closed form = generic helper."""
    rng = np.random.default_rng(seed)
    goal = random_unit(rng)
    a = rotation(random_unit(rng), angle) @ goal
    # ȧ = ω × a is tangent to the sphere; the leaf is defined on all of R³, so also test
    # arbitrary velocities.
    xd = (
        np.cross(omega_scale * random_unit(rng), a) if tangent else omega_scale * rng.normal(size=3)
    )
    check_against_helper(AxisTargetRmp(metric=metric), a - goal, xd)


def test_vectorized_equals_single():
    rng = np.random.default_rng(1)
    K = 6
    x, xd = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    x[0] = 0.0
    gains, sigmas = rng.uniform(0.1, 3, K), rng.uniform(0.1, 2, K)
    for metric in ("uniform", "stretch"):
        batched = AxisTargetRmp(gain=gains, blend_length=sigmas, metric=metric)
        rmp, phi = batched(x, xd), batched.potential(x)
        for k in range(K):
            one = AxisTargetRmp(gain=gains[k], blend_length=sigmas[k], metric=metric)
            single = one(x[k : k + 1], xd[k : k + 1])
            # One instance and six: numpy's loops may round differently, by a few ulps.
            assert_equal_to_rounding(rmp.f[k], single.f[0])
            assert_equal_to_rounding(rmp.M[k], single.M[0])
            assert_equal_to_rounding(phi[k], one.potential(x[k : k + 1])[0])


@pytest.mark.parametrize("metric", ["uniform", "stretch"])
def test_lyapunov_in_axis_space(metric):
    """100 random axis offsets (‖x‖ ≤ 2) and tangent velocities: V never increases, x → 0."""
    rng = np.random.default_rng(11)
    goal = random_unit(rng, 100)
    a = np.einsum("kij,kj->ki", random_rotation(rng, 100), goal)
    xd = np.cross(rng.normal(size=(100, 3)), a)
    a[0], xd[0] = goal[0], 0.0  # at rest at the target
    x, xd, V = lyapunov_run(AxisTargetRmp(metric=metric), a - goal, xd, dt=0.04, steps=400)
    assert np.all(np.linalg.norm(x, axis=1) < 1e-3)
    assert np.all(V[-1] <= 1e-4 * V[0] + 1e-12)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(blend_length=0.0), "blend_length"),
        (dict(isotropy_length=-1.0), "isotropy_length"),
        (dict(weight_goal=1.0, weight_far=5.0), "weight_far"),
        (dict(gain=-1.0), "gain"),
        (dict(damping=-1.0), "damping"),
        (dict(sharpness=0.0), "sharpness"),
        (dict(isotropic_floor=0.0, metric="stretch"), "isotropic_floor"),
        (dict(metric="cosine"), "stretch, uniform"),
        (dict(gain=[1.0, 2.0], blend_length=[1.0, 2.0, 3.0]), "blend_length"),
    ],
)
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        AxisTargetRmp(**kwargs)


def test_bad_states_raise():
    leaf = AxisTargetRmp()
    with pytest.raises(ValueError, match="x"):
        leaf(np.array([[np.nan, 0, 0]]), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="x"):
        leaf(np.zeros((1, 2)), np.zeros((1, 2)))


# -- axis_targets ------------------------------------------------------------------------------


def test_axis_targets_are_columns():
    rng = np.random.default_rng(2)
    R, R_goal = random_rotation(rng), random_rotation(rng)
    targets = axis_targets(R, R_goal, ("x", "z"))
    assert isinstance(targets, AxisTargets) and targets.axes == ("x", "z")
    assert np.array_equal(targets.current, np.stack([R[:, 0], R[:, 2]]))
    assert np.array_equal(targets.goal, np.stack([R_goal[:, 0], R_goal[:, 2]]))
    assert np.array_equal(targets.offset, targets.current - targets.goal)
    assert np.all(np.linalg.norm(targets.offset, axis=-1) <= 2.0 + 1e-12)
    same = axis_targets(R, R, "xyz")
    assert np.array_equal(same.offset, np.zeros((3, 3)))
    assert np.array_equal(same.angle, np.zeros(3))
    assert axis_targets(R, R_goal, "y").current.shape == (1, 3)


def test_axis_targets_angle_and_two_axes_fix_orientation():
    """A rotation about z leaves z's offset 0 but not x's; the angle is recovered."""
    rng = np.random.default_rng(3)
    R_goal = random_rotation(rng)
    for angle in (1e-3, 0.4, 2.0, np.pi):
        R = R_goal @ rotation(np.array([0.0, 0.0, 1.0]), angle)
        targets = axis_targets(R, R_goal, ("x", "z"))
        assert np.linalg.norm(targets.offset[1]) < 1e-15
        assert np.isclose(targets.angle[0], angle, rtol=1e-7, atol=1e-12)


def test_axis_targets_batched():
    rng = np.random.default_rng(4)
    R, R_goal = random_rotation(rng, 5), random_rotation(rng, 5)
    targets = axis_targets(R, R_goal)
    assert targets.current.shape == (5, 2, 3)
    for k in range(5):
        one = axis_targets(R[k], R_goal[k])
        assert np.array_equal(targets.current[k], one.current)
        assert np.array_equal(targets.goal[k], one.goal)
    # One goal for every frame broadcasts.
    assert axis_targets(R, R_goal[0]).goal.shape == (5, 2, 3)


@pytest.mark.parametrize(
    ("R", "R_goal", "axes", "name"),
    [
        (2 * np.eye(3), np.eye(3), "xz", "R_WF"),
        (np.eye(3), np.diag([1.0, 1.0, -1.0]), "xz", "R_WF_goal"),
        (np.eye(3)[:2], np.eye(3), "xz", "R_WF"),
        (np.full((3, 3), np.nan), np.eye(3), "xz", "R_WF"),
        (np.eye(3), np.eye(3), "xw", "axes"),
        (np.eye(3), np.eye(3), "xx", "axes"),
        (np.eye(3), np.eye(3), "", "axes"),
        (np.stack([np.eye(3)] * 2), np.stack([np.eye(3)] * 3), "xz", "R_WF_goal"),
    ],
)
def test_axis_targets_validation(R, R_goal, axes, name):
    with pytest.raises(ValueError, match=name):
        axis_targets(R, R_goal, axes)


# -- a pose's orientation from two axis targets ------------------------------------------------


def test_two_axis_targets_drive_a_rotation_to_its_goal():
    """Orientation-only RMP tree: root ω (angular velocity), leaves ax and az targets.

    ``a_i = R e_i``, ``ȧ_i = ω × a_i`` so ``J_i = −[a_i]×`` and ``J̇_iω = ω × (ω × a_i)``;
    the root resolves ``ω̇ = M⁺f`` of the pullback. By Theorem 1 the root is a GDS, so V
    (the two leaves' sum) must not increase. Starts have ``V < 0.9 Φ(2)``, below the
    energy of the unstable equilibria with an antipodal axis (180° turns about x, y or
    z), and must all converge to ``R_goal``.
    """
    rng = np.random.default_rng(5)
    leaf = AxisTargetRmp()
    columns = [AXES["x"], AXES["z"]]
    phi_antipodal = leaf.potential(np.array([[2.0, 0.0, 0.0]]))[0]
    K = 50

    def axes_state(R, omega):
        a = np.swapaxes(R[:, :, columns], 1, 2)  # (K, 2, 3)
        ad = cross(omega[:, None, :], a)
        return a, ad

    def energy(R, omega):
        a, ad = axes_state(R, omega)
        x, xd = (a - goal).reshape(-1, 3), ad.reshape(-1, 3)
        M = leaf.metric(x)
        V = 0.5 * np.einsum("ki,kij,kj->k", xd, M, xd) + leaf.potential(x)
        return V.reshape(-1, 2).sum(axis=1)

    def omega_dot(R, omega):
        a, ad = axes_state(R, omega)
        rmp = leaf((a - goal).reshape(-1, 3), ad.reshape(-1, 3))
        f, M = np.zeros((K, 3)), np.zeros((K, 3, 3))
        for i in range(2):  # the two axis children of the root
            value = TaskMapValue(
                y=a[:, i] - goal[:, i],
                J=-skew(a[:, i]),
                Jdot_xdot=cross(omega, cross(omega, a[:, i])),
            )
            child = type(rmp)(rmp.f.reshape(K, 2, 3)[:, i], rmp.M.reshape(K, 2, 3, 3)[:, i])
            root = pullback(child, value, K)
            f, M = f + root.f, M + root.M
        return np.linalg.solve(M, f[..., None])[..., 0]

    # Random goals and starts (rejecting those with V ≥ 0.9 Φ(2)).
    R_goal = random_rotation(rng, 20 * K)
    R0 = R_goal @ random_rotation(rng, 20 * K)
    omega0 = 0.5 * rng.normal(size=(20 * K, 3))
    goal = np.swapaxes(R_goal[:, :, columns], 1, 2)
    keep = np.flatnonzero(energy(R0, omega0) < 0.9 * phi_antipodal)[:K]
    assert keep.size == K
    R, omega, goal, R_goal = R0[keep], omega0[keep], goal[keep], R_goal[keep]

    def rk4(R, omega, dt):
        # Classic RK4 on (R, ω) with Ṙ = [ω]×R (R's entries; the drift off SO(3) is O(dt⁵)).
        def deriv(s):
            Rs, w = s
            return skew(w) @ Rs, omega_dot(Rs, w)

        k1 = deriv((R, omega))
        k2 = deriv((R + 0.5 * dt * k1[0], omega + 0.5 * dt * k1[1]))
        k3 = deriv((R + 0.5 * dt * k2[0], omega + 0.5 * dt * k2[1]))
        k4 = deriv((R + dt * k3[0], omega + dt * k3[1]))
        return (
            R + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            omega + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
        )

    dt, V_prev = 0.05, energy(R, omega)
    V0 = V_prev
    for _ in range(400):
        full = rk4(R, omega, dt)
        R, omega = rk4(*rk4(R, omega, dt / 2), dt / 2)
        V_new = energy(R, omega)
        # Same tolerance as lyapunov_run: step-doubling error + rounding floor.
        bound = np.abs(V_new - energy(*full)) + 1e-12 * (1 + np.abs(V_new))
        assert np.all(V_new - V_prev <= bound)
        V_prev = V_new
    angle_error = np.arccos(
        np.clip((np.trace(np.swapaxes(R_goal, 1, 2) @ R, axis1=1, axis2=2) - 1) / 2, -1, 1)
    )
    assert np.all(angle_error < 1e-3)
    assert np.all(np.linalg.norm(omega, axis=1) < 1e-3)
    assert np.all(V_prev <= 1e-4 * V0)
