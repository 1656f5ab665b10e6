"""The speed paths give the RMPs of the straightforward computations they replace.

- each leaf's unchecked evaluation (``evaluator(leaf)``, what the Drake layer calls)
  against ``__call__`` (bit for bit: the same code on the same inputs);
- the joint-limit and attractor leaves' float paths for few instances against their
  numpy paths (bit for bit: the same formula on floats and on arrays);
- the joint-space system's in-place pullback against the explicit ``Σ Jᵀ f``, ``Σ JᵀMJ``;
- a subclass that overrides ``__call__`` is always called through it.

Two code paths (a fast form and its reference, Python floats and numpy, per instance and
vectorized) agree to rounding (:func:`_close`: libm and numpy's vectorized loops may
differ by an ulp, on another CPU or numpy build); the same code run twice on the same
inputs agrees bit for bit (:func:`_same`).
"""

from __future__ import annotations

import numpy as np
import pytest
from drake_models import ARM_DOF, arm_control_points, make_arm_plant
from hypothesis import given, settings
from hypothesis import strategies as st
from numerics import assert_equal_to_rounding, rounding_atol

from rmp_drake import RmpFlowBuilder
from rmp_drake.core.leaves import (
    AttractorRmp,
    CollisionRmp,
    D3CollisionRmp,
    DampingRmp,
    JointLimitRmp,
    PostureRmp,
    VelocityLimitRmp,
)
from rmp_drake.core.leaves import joint_limits as joint_limits_module
from rmp_drake.core.leaves.base import evaluator
from rmp_drake.core.rmp import Rmp

SETTINGS = settings(max_examples=40, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def _same(a: Rmp, b: Rmp) -> None:
    """Bit for bit: the same evaluation."""
    np.testing.assert_array_equal(a.f, b.f)
    np.testing.assert_array_equal(a.M, b.M)


@SETTINGS
@given(seeds, st.integers(1, 40))
def test_collision_unchecked_evaluation_equals_the_call(seed, K):
    """Inside and outside contact and r_w, approaching and receding."""
    rng = np.random.default_rng(seed)
    leaf = CollisionRmp(
        influence_radius=rng.uniform(0.02, 0.2, K),
        contact_length=rng.uniform(0.002, 0.05, K),
        weight=rng.uniform(1.0, 200.0, K),
        rest_fraction=rng.uniform(0.01, 1.0, K),
        speed_scale=rng.uniform(0.05, 1.0, K),
        repulsion=rng.uniform(0.0, 30.0, K),
        damping=rng.uniform(0.0, 100.0, K),
    )
    x = rng.choice([-1.0, 1.0], (K, 1)) * rng.uniform(0.0, 0.3, (K, 1))
    x[rng.random(K) < 0.2] = 0.0
    xd = rng.normal(size=(K, 1)) * rng.choice([0.0, 0.1, 2.0], (K, 1))
    _same(leaf(x, xd), evaluator(leaf)(x, xd))


def _joint_limit_paths(leaf, x, xd, monkeypatch) -> tuple[Rmp, Rmp]:
    """``leaf._evaluate`` through the per-joint float path and through the numpy path."""
    monkeypatch.setattr(joint_limits_module, "SCALAR_MAX_INSTANCES", x.shape[0])
    per_joint = leaf._evaluate(x, xd)
    monkeypatch.setattr(joint_limits_module, "SCALAR_MAX_INSTANCES", 0)
    return per_joint, leaf._evaluate(x, xd)


@pytest.mark.parametrize("barrier", [False, True])
@pytest.mark.parametrize("literal", [False, True])
@pytest.mark.parametrize("K", [1, 7, 14, joint_limits_module.SCALAR_MAX_INSTANCES + 5])
def test_joint_limit_per_joint_path_equals_the_numpy_path(barrier, literal, K, monkeypatch):
    rng = np.random.default_rng(K)
    lower, upper = rng.uniform(-2.5, -0.5, K), rng.uniform(0.5, 2.5, K)
    extra = dict(barrier_force=50.0, barrier_weight=5.0, barrier_damping=3.0) if barrier else {}
    leaf = JointLimitRmp(lower, upper, speed_scale=0.3, weight=0.2, literal_eq39=literal, **extra)
    # Inside, at and past both limits; at rest, slow and fast.
    q = rng.uniform(lower - 0.3, upper + 0.3)
    q[: min(K, 2)] = [lower[0], upper[min(1, K - 1)]][: min(K, 2)]
    qd = rng.normal(size=K) * rng.choice([0.0, 0.05, 1.0, 5.0], K)
    x, xd = q[:, None], qd[:, None]
    _same(leaf(x, xd), evaluator(leaf)(x, xd))
    _same(*_joint_limit_paths(leaf, x, xd, monkeypatch))


def test_joint_limit_shared_parameters_per_joint(monkeypatch):
    leaf = JointLimitRmp(-1.0, 1.0, speed_scale=0.2, barrier_force=10.0)
    q, qd = np.array([-1.05, -0.95, 0.0, 0.97]), np.array([-0.5, 0.3, 0.0, 2.0])
    _same(*_joint_limit_paths(leaf, q[:, None], qd[:, None], monkeypatch))


def test_velocity_limit_zero_path_is_exactly_zero_and_shared():
    leaf = VelocityLimitRmp(np.full(5, 2.0), onset=0.8)
    slow = np.full((5, 1), 1.5)  # below 0.8 · 2 on every joint
    unchecked = evaluator(leaf)
    a, b = unchecked(np.zeros((5, 1)), slow), unchecked(np.zeros((5, 1)), -slow)
    assert a is b and not a.f.flags.writeable
    np.testing.assert_array_equal(a.f, 0.0)
    np.testing.assert_array_equal(a.M, 0.0)
    # One joint above the onset: the general formula, zeros elsewhere.
    fast = slow.copy()
    fast[2] = 1.9
    rmp = unchecked(np.zeros((5, 1)), fast)
    assert rmp.f[2, 0] < 0 and rmp.M[2, 0, 0] > 0
    np.testing.assert_array_equal(np.delete(rmp.f, 2), 0.0)


@pytest.mark.parametrize("K", [1, 3])
def test_posture_and_damping_cached_metrics(K):
    rng = np.random.default_rng(K)
    n = 5
    q0 = rng.normal(size=n)
    posture = PostureRmp(q0, gain=2.0, damping=0.5, weight=0.3)
    damping = DampingRmp(rng.uniform(0, 1, n), damping=np.full(K, 1.5))
    x, xd = rng.normal(size=(K, n)), rng.normal(size=(K, n))
    for _ in range(2):  # the second call reuses the cached metrics
        rmp = evaluator(posture)(x, xd)
        assert_equal_to_rounding(rmp.f, 0.3 * (2.0 * (q0 - x) - 0.5 * xd))
        # The cached metrics are the constants themselves.
        np.testing.assert_array_equal(rmp.M, np.broadcast_to(0.3 * np.eye(n), (K, n, n)))
        d = evaluator(damping)(x, xd)
        # A product with B in another order: ulps of its largest term, |1.5 ẋ_i B_ij|.
        terms = 1.5 * np.abs(xd).max() * np.abs(damping.B).max()
        assert_equal_to_rounding(d.f, -1.5 * xd @ damping.B, scale=max(1.0, n * terms))
        np.testing.assert_array_equal(d.M, np.broadcast_to(damping.B, (K, n, n)))
    assert not rmp.M.flags.writeable and not d.M.flags.writeable


def test_attractor_unchecked_evaluation_equals_the_call():
    rng = np.random.default_rng(0)
    for K in (2, 20):
        leaf = AttractorRmp(3, sharpness=5.0)
        x, xd = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
        _same(evaluator(leaf)(x, xd), leaf(x, xd))


def test_subclasses_that_override_call_are_called_through_it():
    class Halved(D3CollisionRmp):
        def __call__(self, x, xd):
            rmp = super().__call__(x, xd)
            return Rmp(0.5 * rmp.f, rmp.M)

    plain, halved = D3CollisionRmp(), Halved()
    assert evaluator(plain) == plain._evaluate
    assert evaluator(halved) is halved
    x, xd = np.array([[0.1]]), np.array([[-1.0]])
    np.testing.assert_array_equal(evaluator(halved)(x, xd).f, 0.5 * plain(x, xd).f)


def test_joint_space_system_is_the_explicit_pullback():
    """joint_space sums joint limits, velocity limits, posture and damping on the
    configuration space in place; the explicit pullback Σ Jᵀ f, Σ JᵀMJ of the same leaf
    RMPs agrees to rounding (the sums differ only in order)."""
    _, plant, scene_graph = make_arm_plant()
    rmp = RmpFlowBuilder(plant)
    rmp.add_position_target("tool", "arm_tool")
    rmp.add_control_points(arm_control_points())
    rmp.add_obstacles_from_scene_graph(scene_graph, prefix="obstacle")
    rmp.add_joint_limits()
    rmp.add_velocity_limits(onset=0.1)
    rmp.add_posture(0.1 * np.ones(ARM_DOF))
    rmp.add_damping(damping=2.0, weight=np.linspace(0.01, 0.1, ARM_DOF))
    controller = rmp.build()
    system = controller.GetSubsystemByName("joint_space")
    context = controller.CreateDefaultContext()
    controller.GetInputPort("p_WT_tool").FixValue(context, [0.2, 0.1, 0.5])
    rng = np.random.default_rng(3)
    for _ in range(5):
        state = np.concatenate([rng.uniform(-2.6, 2.6, ARM_DOF), 3 * rng.normal(size=ARM_DOF)])
        controller.GetInputPort("state").FixValue(context, state)
        sub = controller.GetSubsystemContext(system, context)
        out = system.GetOutputPort("rmp").Eval(sub)
        spaces = system.GetInputPort("task_spaces").Eval(sub)
        f, M = 0.0, 0.0
        for group in system.groups:
            space = spaces[group.space]
            leaf_rmp = group.leaf(space.y[group.indices], space.yd[group.indices])
            J = space.J[group.indices]
            f = f + np.einsum("kmn,km->n", J, leaf_rmp.f)
            M = M + np.einsum("kmn,kml,klp->np", J, leaf_rmp.M, J)
        assert out.identity and out.f.shape == (1, ARM_DOF)
        np.testing.assert_allclose(out.f[0], f, rtol=1e-13, atol=1e-13 * np.abs(f).max())
        np.testing.assert_allclose(out.M[0], M, rtol=1e-13, atol=1e-13 * np.abs(M).max())
    assert {g.name for g in system.groups} == {
        "joint_limits",
        "velocity_limits",
        "posture",
        "damping",
    }


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=False), min_size=3, max_size=3)
)
def test_demo_monitor_norm_is_numpys(v):
    """The demo's settle test takes its speeds with numpy's norm formula: the same value
    to rounding (a dot product through another entry point, then a correctly rounded
    square root)."""
    from rmp_drake.simulation.runner import _norm

    v = np.array(v)
    reference = np.linalg.norm(v)
    assert abs(_norm(v) - reference) <= rounding_atol(scale=reference)


@SETTINGS
@given(
    seeds,
    st.integers(1, 12),
    st.integers(1, 4),
    st.sampled_from(["stretch", "uniform"]),
    st.booleans(),
)
def test_attractor_per_instance_assembly_equals_the_numpy_path(seed, K, m, metric, shared):
    """The per-instance path's float assembly of ``M = aI + b xxᵀ`` and ``f = c_x x + c_v ẋ``
    gives the numpy path's values to rounding, for shared and per-instance parameters, on
    states with zero offsets, radial and zero velocities."""
    import rmp_drake.core.leaves.attractor as attractor

    rng = np.random.default_rng(seed)
    size = None if shared else K
    leaf = AttractorRmp(
        m,
        metric=metric,
        gain=rng.uniform(0, 5, size),
        sharpness=rng.uniform(0.1, 20, size),
        blend_length=rng.uniform(0.05, 1, size),
        isotropy_length=rng.uniform(0.05, 1, size),
    )
    x = rng.normal(size=(K, m)) * rng.choice([0.0, 1e-9, 0.1, 3.0], size=(K, 1))
    xd = rng.normal(size=(K, m)) * rng.choice([0.0, 0.3, 3.0], size=(K, 1))
    xd[::3] = 2.0 * x[::3]  # radial velocities
    assert K <= attractor.SCALAR_MAX_INSTANCES
    per_instance = evaluator(leaf)(x, xd)
    a, b, cx, cv = leaf._terms_vectorized(x, xd)[:4]
    M = a[:, :, None] * np.eye(m)[None]
    if metric == "stretch":
        M = M + b[:, :, None] * (x[:, :, None] * x[:, None, :])
    assert_equal_to_rounding(per_instance.f, cx * x + cv * xd)
    assert_equal_to_rounding(per_instance.M, M)
