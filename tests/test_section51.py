"""Tests of the Section 5.1 demonstrations (``rmp_drake.section51``): the claims, measured.

Coarse settings (5 rays, ``rtol = 1e-7`` in 2-D, ``1e-9`` in 1-D, coarse output
sampling) keep the whole file well under a minute; the figures use finer settings
(``docs/figures.md``). Every threshold below sits between the "with" number and the
"without" number measured at these settings, with the margins stated.
"""

from __future__ import annotations

import numpy as np
import pytest
from leaf_checks import RTOL, assert_natural_form_is_gds, matches, numeric_gds

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.collision import D3CollisionRmp
from rmp_drake.core.task_map import SphereDistanceMap
from rmp_drake.section51.barrier_1d import (
    BARRIER_VARIANTS,
    Barrier1D,
    Barrier1DConfig,
    simulate_barrier_1d,
)
from rmp_drake.section51.integrator import integrate
from rmp_drake.section51.particle_2d import (
    BREAK_FREE_VARIANTS,
    FAN_VARIANTS,
    CurvatureFreeAttractorRmp,
    CurvatureFreeCollisionRmp,
    Particle2DConfig,
    ParticleFan,
    VelocityFreeCollisionRmp,
    break_free_config,
    contact_incidence,
    energy_drift,
    energy_ratio,
    fan_initial_state,
    goal_distance,
    min_distance,
    oscillation,
    simulate_fan,
    time_near_obstacle,
    time_to_goal,
)
from rmp_drake.section51.pieces import (
    ConstantMetricRmp,
    DroppedJdotMap,
)

BARRIER_TEST = Barrier1DConfig(t_end=10.0, dt_out=0.02, rtol=1e-9, atol=1e-11)
FAN_TEST = Particle2DConfig(n_rays=5, dt_out=0.01, rtol=1e-7, atol=1e-9)


@pytest.fixture(scope="module")
def barrier():
    """The 1-D experiment at test settings (≈ 3 s)."""
    return simulate_barrier_1d(BARRIER_TEST)


_FAN_CACHE: dict[tuple[str, str], object] = {}


def fan(name: str, scene: str = "fan"):
    """A fan run at test settings, computed once per session."""
    key = (scene, name)
    if key not in _FAN_CACHE:
        config = FAN_TEST if scene == "fan" else break_free_config(FAN_TEST)
        _FAN_CACHE[key] = simulate_fan(config, name)
    return _FAN_CACHE[key]


# ----------------------------------------------------------------------------------------
# Building blocks
# ----------------------------------------------------------------------------------------


def test_integrator_accuracy_and_freeze():
    # Harmonic oscillator: the global error at rtol 1e-10 is ~1e-9 over 10 periods.
    t = np.linspace(0.0, 20 * np.pi, 101)
    traj = integrate(lambda y: np.array([y[1], -y[0]]), np.array([1.0, 0.0]), t, rtol=1e-10)
    assert np.max(np.abs(traj.y[:, 0] - np.cos(t))) < 1e-7
    assert np.all(np.isinf(traj.frozen_at))
    # Freezing: x' = 1 frozen once x ≥ 0.5 after a step (here steps land on the outputs,
    # 0.1 apart, so at most one step late); the other component keeps going.
    traj = integrate(
        lambda y: np.ones(2),
        np.zeros(2),
        np.linspace(0.0, 1.0, 11),
        freeze=lambda y: np.array([y[0] >= 0.5, False]),
    )
    assert traj.y[-1, 1] == pytest.approx(1.0)
    assert 0.5 - 1e-12 <= traj.y[-1, 0] <= 0.6 + 1e-12
    assert traj.frozen_at[0] == pytest.approx(traj.y[-1, 0])


def test_dropped_jdot_changes_task_acceleration_by_exactly_minus_zdot_squared():
    # z = ln(1+q): J̇q̇ = −ż². With J̇ẋ the root reproduces the leaf's z̈ = f/M; without
    # it z̈ = f/M − ż²; with the damping also − c_d ż|ż| (module docstring), to rounding.
    system = Barrier1D(BARRIER_TEST)
    trees = {name: system.tree(name) for name in BARRIER_VARIANTS}
    rng = np.random.default_rng(0)
    for _ in range(20):
        z, zd = rng.uniform(0.1, 3.0), rng.uniform(-3.0, 3.0)
        q, qd = np.expm1(z), zd * (1.0 + np.expm1(z))
        rmp = system.designed(np.array([[z]]), np.array([[zd]]))
        a_leaf = rmp.f[0, 0] / rmp.M[0, 0, 0]
        expected = {
            "with_jdot": a_leaf,
            "without_jdot": a_leaf - zd**2,
            "without_jdot_damped": a_leaf - zd**2 - BARRIER_TEST.damping * zd * abs(zd),
        }
        for name, root in trees.items():
            qdd = root.solve(np.array([q]), np.array([qd])).qdd[0]
            zdd = qdd / (1.0 + q) - (qd / (1.0 + q)) ** 2  # J q̈ + J̇q̇
            assert zdd == pytest.approx(expected[name], rel=1e-9, abs=1e-9), name


def test_dropped_jdot_map_keeps_value_and_jacobian():
    inner = SphereDistanceMap(np.zeros((1, 2)), np.array([1.0]))
    x, xd = np.array([[2.0, 0.5]]), np.array([[0.3, -1.0]])
    a, b = inner(x, xd), DroppedJdotMap(inner)(x, xd)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.J, b.J)
    assert np.all(a.Jdot_xdot != 0) and np.all(b.Jdot_xdot == 0)


def _d3_states():
    s = np.array([[0.05], [0.2], [0.45], [0.7], [0.3], [0.1]])
    sd = np.array([[-1.0], [-0.3], [-2.0], [-1.0], [0.5], [0.0]])
    return s, sd


def test_curvature_free_collision_drops_exactly_xi_and_Xi():
    # Reference: the curvature terms of the leaf's own GDS by difference quotients
    # (leaf_checks.numeric_gds), within their error bounds.
    kwargs = dict(influence_radius=0.5, speed_scale=0.5, repulsion=10.0, damping=0.7)
    full, free = D3CollisionRmp(**kwargs), CurvatureFreeCollisionRmp(**kwargs)
    s, sd = _d3_states()
    a, b = full(s, sd), free(s, sd)
    spec = full.gds()
    for k in range(s.shape[0]):
        numeric = numeric_gds(spec, s[k], sd[k])
        assert matches(b.f[k] - a.f[k], numeric.xi, numeric.f_scale)
        assert matches(a.M[k] - b.M[k], numeric.Xi, numeric.M_scale)
        assert b.M[k, 0, 0] == pytest.approx(spec.G(s[k], sd[k])[0, 0], rel=1e-12)


def test_velocity_free_collision_is_the_gds_of_its_metric():
    leaf = VelocityFreeCollisionRmp(
        influence_radius=0.5, speed_scale=0.5, repulsion=10.0, damping=0.7
    )
    s, sd = _d3_states()
    rmp = leaf(s, sd)
    assert_natural_form_is_gds(leaf, s, sd)
    for k in range(s.shape[0]):
        w = (0.5 - s[k, 0]) ** 2 / s[k, 0] if s[k, 0] < 0.5 else 0.0
        assert rmp.M[k, 0, 0] == pytest.approx(w, rel=1e-12, abs=1e-15)  # g = w, moving away too


def test_curvature_free_attractor_drops_exactly_xi_M():
    kwargs = dict(
        gain=4.0,
        damping=2.0,
        sharpness=2.0,
        weight_goal=2.0,
        weight_far=0.2,
        blend_length=1.0,
        metric="uniform",
    )
    full, free = AttractorRmp(2, **kwargs), CurvatureFreeAttractorRmp(2, **kwargs)
    rng = np.random.default_rng(1)
    x, xd = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
    a, b = full(x, xd), free(x, xd)
    spec = full.gds()
    for k in range(6):
        numeric = numeric_gds(spec, x[k], xd[k])
        xi, error = numeric.xi["central"]  # ξ_M by difference quotients, within error
        assert np.linalg.norm(xi) > 1e-3  # the term is not trivially zero here
        assert np.all(np.abs(b.f[k] - a.f[k] - xi) <= error + RTOL * numeric.f_scale)
    assert np.array_equal(a.M, b.M)


def test_constant_metric_leaf():
    leaf = ConstantMetricRmp(2, 0.02)
    rmp = leaf(np.ones((3, 2)), np.ones((3, 2)))
    assert np.all(rmp.f == 0) and np.allclose(rmp.M, 0.02 * np.eye(2))
    with pytest.raises(ValueError):
        ConstantMetricRmp(2, 0.0)


@pytest.mark.parametrize("name", FAN_VARIANTS)
def test_batched_fan_equals_one_tree_per_particle(name):
    # The block-diagonal root resolves each particle exactly as its own tree would.
    config = FAN_TEST
    batched = ParticleFan(config, FAN_VARIANTS[name], 3)
    singles = [ParticleFan(config, FAN_VARIANTS[name], 1) for _ in range(3)]
    rng = np.random.default_rng(2)
    x = np.array([[-1.3, 0.2], [0.4, 1.2], [-0.2, -1.25]]) + 0.01 * rng.normal(size=(3, 2))
    v = rng.normal(size=(3, 2))
    v[0] = -x[0] / np.linalg.norm(x[0])  # approaching: the velocity gate is open
    yd = batched.rhs(np.concatenate([x.reshape(-1), v.reshape(-1)]))[6:].reshape(3, 2)
    for k, single in enumerate(singles):
        ref = single.rhs(np.concatenate([x[k], v[k]]))[2:]
        assert yd[k] == pytest.approx(ref, rel=1e-10, abs=1e-10)


# ----------------------------------------------------------------------------------------
# 1-D barrier (Fig. 2)
# ----------------------------------------------------------------------------------------


def test_1d_with_jdot_reproduces_the_designed_leaf(barrier):
    # Tolerance 1e-6: both trajectories are integrated with rtol 1e-9, whose global error
    # on the leaf alone is ~1e-9 (checked below against rtol 1e-11); 1e-6 is > 100× that
    # and > 1e5× below the no-J̇ẋ deviation.
    assert barrier.deviation("with_jdot") < 1e-6
    assert barrier.energy_drift("leaf") < 1e-7  # the leaf is an undamped GDS: V conserved
    assert barrier.energy_drift("with_jdot") < 1e-7
    system = Barrier1D(BARRIER_TEST)
    tight = integrate(
        system.leaf_rhs,
        np.array([BARRIER_TEST.z0, BARRIER_TEST.zd0]),
        barrier.leaf.t,
        rtol=1e-11,
        atol=1e-13,
    )
    assert np.max(np.abs(tight.y[:, 0] - barrier.leaf.z)) < 1e-7


def test_1d_without_jdot_is_inconsistent_and_gains_energy(barrier):
    # Measured at these settings: deviation 2.53, apex energies 1.50 → 1.98 → 2.81.
    assert barrier.deviation("without_jdot") > 0.5
    apex = barrier.apex_energies("without_jdot")
    assert len(apex) >= 3
    assert np.all(np.diff(apex) > 0.2)  # every bounce adds energy
    assert apex[-1] > 1.5 * apex[0]
    assert barrier.max_energy_increase("without_jdot") > 1.0
    # The leaf's own apexes stay at V(0).
    assert np.allclose(barrier.apex_energies("leaf"), apex[0], rtol=1e-7)


def test_1d_nonlinear_damping_restores_stability_not_consistency(barrier):
    # V̇ = −M ż²|ż|(sign ż + c_d) ≤ 0 for c_d = 2: V never increases (to rounding) ...
    run = barrier.runs["without_jdot_damped"]
    assert barrier.max_energy_increase("without_jdot_damped") < 1e-7 * run.V[0]
    assert run.V[-1] < 0.5 * run.V[0]
    assert np.min(run.z) > 0.0
    # ... but the trajectory is not the leaf's (measured 1.08).
    assert barrier.deviation("without_jdot_damped") > 0.5


# ----------------------------------------------------------------------------------------
# 2-D particle (Fig. 3)
# ----------------------------------------------------------------------------------------


def test_neither_curvature_nor_barrier_moves_in_straight_lines():
    run = fan("neither")
    x0, v0 = fan_initial_state(FAN_TEST)
    free = run.t[:, None] < run.contact_time[None, :]
    straight = x0[None] + run.t[:, None, None] * v0[None]
    err = np.where(free[:, :, None], np.abs(run.x - straight), 0.0)
    assert np.max(err) < 1e-9
    # Rays aimed at the obstacle pass into it (no barrier, no curvature).
    assert np.sum(np.isfinite(run.contact_time)) == 3


def test_curvature_only_conserves_K_and_turns_impacts_tangent():
    run, straight = fan("curvature_only"), fan("neither")
    # Corollary 3 / Theorem 1: the root is the GDS (M, G, 0, 0) with G = εI + g nnᵀ, so
    # K = ½ε‖ẋ‖² + ½ g ṡ² is conserved (up to contact). Measured 1.7e-5 at rtol 1e-7
    # (4e-7 at the figures' 1e-9): integration error near the s → 0 singularity.
    assert np.max(energy_drift(run)) < 1e-4
    # Curvature terms alone do not prevent contact (s̈ ≈ β ṡ²/s with β ≤ ½ reaches 0 in
    # finite time) but make the trajectories tangent to the isocontours at contact:
    # |ṡ|/‖ẋ‖ 0.04 against 0.64 for the straight lines, off head-on (exactly 1 in both).
    hit = np.isfinite(run.contact_time)
    assert np.array_equal(hit, np.isfinite(straight.contact_time))
    inc, inc0 = contact_incidence(run), contact_incidence(straight)
    off_axis = hit & (np.abs(fan_initial_state(FAN_TEST)[1][:, 1]) > 1e-9)
    assert np.all(inc[off_axis] < 0.2 * inc0[off_axis])


def test_curvature_and_barrier_never_enter_and_conserve_energy():
    run = fan("curvature_barrier")
    assert not np.any(np.isfinite(run.contact_time))
    assert np.min(min_distance(run)) > 0.1  # measured 0.276
    assert np.max(energy_drift(run)) < 1e-4  # η = 0: V = ½ε‖ẋ‖² + ½gṡ² + Φ conserved


def test_barrier_without_curvature_gains_energy():
    # Ignoring Ξ, ξ and J̇ẋ the root is G ẍ = −∇Φ with a velocity-dependent G: not a GDS.
    # Energy enters on every bounce (measured max V/V(0) 44; with curvature 1.000).
    run = fan("barrier_no_curvature")
    assert np.max(energy_ratio(run)) > 5.0
    assert np.max(energy_ratio(fan("curvature_barrier"))) < 1.0 + 1e-4
    assert np.min(min_distance(run)) < 0.5 * np.min(min_distance(fan("curvature_barrier")))


def test_attractor_reaches_the_goal_without_contact():
    run = fan("attractor")
    assert not np.any(np.isfinite(run.contact_time))
    assert np.min(min_distance(run)) > 0.05  # measured 0.131
    assert np.max(goal_distance(run, FAN_TEST.goal)) < 0.01  # measured 1.3e-3
    assert np.all(np.isfinite(time_to_goal(run, FAN_TEST.goal)))
    # Damped GDS (Proposition 1): V non-increasing, so never above V(0).
    assert np.max(energy_ratio(run)) < 1.0 + 1e-6


def test_ignoring_curvature_oscillates_more_near_the_obstacle():
    keep, ignore = fan("attractor"), fan("attractor_no_curvature")
    _, tv_keep = oscillation(keep, FAN_TEST.r_w)
    _, tv_ignore = oscillation(ignore, FAN_TEST.r_w)
    # Total variation of ṡ within r_w: measured 46.9 vs 30.7 (+53 %).
    assert np.sum(tv_ignore) > 1.3 * np.sum(tv_keep)
    # Closer approaches (0.011 vs 0.131), energy gain (1.35 vs 1) and a later arrival.
    assert np.min(min_distance(ignore)) < 0.25 * np.min(min_distance(keep))
    assert np.max(energy_ratio(ignore)) > 1.1
    ttg_keep, ttg_ignore = time_to_goal(keep, FAN_TEST.goal), time_to_goal(ignore, FAN_TEST.goal)
    assert np.mean(ttg_ignore) > 1.2 * np.mean(ttg_keep)


def test_velocity_free_metric_is_slower_to_break_free():
    # Break-free scene: start at s = 0.1, goal away from the obstacle. The velocity-free
    # metric keeps weighting the obstacle's normal while moving away (D.3's u(ṡ ≥ 0) = 0).
    scene = break_free_config(FAN_TEST)
    d3, vf = (fan(name, "break_free") for name in BREAK_FREE_VARIANTS)
    assert np.mean(time_to_goal(vf, scene.goal)) > 1.05 * np.mean(time_to_goal(d3, scene.goal))
    assert np.mean(time_near_obstacle(vf, scene.r_w)) > 1.1 * np.mean(
        time_near_obstacle(d3, scene.r_w)
    )
    for run in (d3, vf):
        assert not np.any(np.isfinite(run.contact_time))
        assert np.max(goal_distance(run, scene.goal)) < 0.01
