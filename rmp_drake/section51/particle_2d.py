"""The 2-D particle demonstration (Fig. 3).

Fans of particles past a circular obstacle, with and without the curvature terms.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rmp_drake.core.leaves.attractor import AttractorRmp
from rmp_drake.core.leaves.collision import D3CollisionRmp
from rmp_drake.core.leaves.generic import check_state
from rmp_drake.core.rmp import Rmp
from rmp_drake.core.task_map import (
    AffineMap,
    SphereDistanceMap,
    TargetOffsetMap,
)
from rmp_drake.core.tree import RmpRoot
from rmp_drake.section51.integrator import integrate
from rmp_drake.section51.pieces import (
    ConstantMetricRmp,
    DroppedJdotMap,
)


class CurvatureFreeCollisionRmp(D3CollisionRmp):
    """:class:`D3CollisionRmp` with its curvature terms ignored: ``[−∂ₛΦ − ηgṡ, g]``.

    ``ξ`` and ``Ξ`` are dropped (metric ``g = w u`` instead of ``g + Ξ``). Use it behind
    a :class:`DroppedJdotMap` to drop the root curvature ``η_{G;S}`` entirely (module
    docstring). Not a GDS. Same arguments as :class:`D3CollisionRmp`.
    """

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """Natural-form RMPs ``[−∂ₛΦ − η g ṡ, g]``.

        Args:
            x: Distances ``s``, shape ``(K, 1)``.
            xd: Distance rates ``ṡ``, shape ``(K, 1)``.
        """
        x, xd = check_state(type(self).__name__, x, xd, 1, self.batch_size)
        p = self._params
        s, sd = x[:, 0], xd[:, 0]
        s_c = np.where(s < p["s_min"], p["s_min"], s)
        w, _, u, _, dPhi = self._terms(s_c, sd, p)
        g = w * u
        f = -dPhi - p["eta"] * g * sd
        return Rmp(f[:, None], g[:, None, None])


class VelocityFreeCollisionRmp(D3CollisionRmp):
    """:class:`D3CollisionRmp` with the velocity gate removed: ``g = w(s)``.

    A GDS with a velocity-free metric (``u ≡ 1``, so ``Ξ = 0`` and ``ξ = ½ w′ ṡ²``); the
    metric no longer vanishes when moving away from the obstacle. Same arguments as
    :class:`D3CollisionRmp`.
    """

    def _terms(self, s, sd, p):
        # D3's weight and potential slope with the gate u ≡ 1 (u′ = 0).
        w, dw, _, _, dPhi = super()._terms(s, sd, p)
        return w, dw, 1.0 + 0.0 * sd, 0.0 * sd, dPhi


class CurvatureFreeAttractorRmp(AttractorRmp):
    """:class:`AttractorRmp` without its curvature term: ``[−γ_p M∇Φ̃ − γ_d Mẋ, M]``.

    Eq. (21) without ``−M⁻¹ξ_M``; not a GDS. Same arguments as :class:`AttractorRmp`.
    """

    def __call__(self, x: np.ndarray, xd: np.ndarray) -> Rmp:
        """The attractor's RMP with ``ξ_M`` added to its force (so cancelled).

        Args:
            x: Offsets from the goals, shape ``(K, dim)``.
            xd: Velocities, shape ``(K, dim)``.
        """
        rmp = super().__call__(x, xd)
        return Rmp(rmp.f + self.curvature_force(x, xd), rmp.M)


@dataclass(frozen=True)
class Particle2DConfig:
    """Parameters of the 2-D particle demonstration (Fig. 3). Lengths in m, times in s.

    Attributes:
        center: Obstacle centre.
        radius: Obstacle radius.
        r_w: Collision leaf radius of action.
        sigma: Collision leaf velocity-gate width [m/s].
        alpha: Collision leaf repulsive gain (variants with a barrier) [m/s²].
        eta: Collision leaf damping gain ``B = ηg`` [1/s].
        s_min: Collision leaf evaluation floor; a particle with ``s ≤ s_min`` is in
            contact and is frozen.
        epsilon: The regularizing metric ``[0, εI]`` at the particle.
        start: Start position of every particle of the fan.
        speed: Initial speed.
        fan_half_angle: Half-angle of the fan of initial velocity directions [rad].
        fan_center_angle: Direction of the fan's centre [rad] (0: toward +x).
        n_rays: Number of particles in the fan.
        goal: Attractor goal.
        gain: Attractor ``γ_p``.
        damping: Attractor ``γ_d``.
        attractor_eta: Attractor softmax sharpness ``η``.
        w_u: Attractor weight at the goal.
        w_l: Attractor weight far away.
        attractor_sigma: Attractor weight length scale.
        metric: Attractor metric, ``"uniform"`` or ``"stretch"``.
        t_end: Duration.
        dt_out: Output sampling interval.
        rtol: Integrator relative tolerance.
        atol: Integrator absolute tolerance.
    """

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 1.0
    r_w: float = 0.5
    sigma: float = 0.5
    alpha: float = 10.0
    eta: float = 0.0
    s_min: float = 1e-6
    epsilon: float = 0.02
    start: tuple[float, float] = (-3.0, 0.0)
    speed: float = 2.0
    fan_half_angle: float = float(np.pi / 6)
    fan_center_angle: float = 0.0
    n_rays: int = 15
    goal: tuple[float, float] = (2.5, 1.0)
    gain: float = 4.0
    damping: float = 2.0
    attractor_eta: float = 2.0
    w_u: float = 2.0
    w_l: float = 0.2
    attractor_sigma: float = 1.0
    metric: str = "uniform"
    t_end: float = 12.0
    dt_out: float = 0.005
    rtol: float = 1e-9
    atol: float = 1e-11


@dataclass(frozen=True)
class FanVariant:
    """One panel of Fig. 3.

    Attributes:
        title: Plot title.
        obstacle: ``"velocity"`` (D.3 metric), ``"velocity_free"`` (``u ≡ 1``) or ``None``.
        curvature: Keep the leaves' curvature terms (``False``: ``Ξ``, ``ξ``, ``ξ_M`` dropped).
        barrier: Keep the repulsive potential (``False``: ``α = 0``).
        attractor: Add the attractor.
        jdot: Keep the obstacle map's ``J̇ẋ`` in the pullback; ``None``: as ``curvature``
            (ignoring curvature at the root drops it too, module docstring).
    """

    title: str
    obstacle: str = "velocity"
    curvature: bool = True
    barrier: bool = True
    attractor: bool = False
    jdot: bool | None = None

    @property
    def keeps_jdot(self) -> bool:
        """Whether the obstacle's pullback keeps ``−M J̇ẋ``."""
        return self.curvature if self.jdot is None else self.jdot


#: The panels of Fig. 3 by name.
FAN_VARIANTS: dict[str, FanVariant] = {
    "curvature_only": FanVariant("(i) curvature terms only", barrier=False),
    "neither": FanVariant("(ii) neither curvature nor barrier", curvature=False, barrier=False),
    "curvature_barrier": FanVariant("(i') curvature + barrier"),
    "barrier_no_curvature": FanVariant("(ii') barrier, curvature ignored", curvature=False),
    "attractor": FanVariant("(iii) with attractor", attractor=True),
    "attractor_no_curvature": FanVariant(
        "(iv) curvature ignored (obstacle and attractor)", curvature=False, attractor=True
    ),
    "attractor_velocity_free": FanVariant(
        "(v) velocity-free obstacle metric", obstacle="velocity_free", attractor=True
    ),
    "attractor_leaf_curvature_ignored": FanVariant(
        "(iv') leaf curvature ignored, J̇ẋ kept", curvature=False, attractor=True, jdot=True
    ),
}


@dataclass(frozen=True)
class FanRun:
    """A fan of ``N`` particles integrated together.

    Attributes:
        name: The variant name (a key of :data:`FAN_VARIANTS`).
        t: Times, shape ``(T,)``.
        x: Positions, shape ``(T, N, 2)``.
        xd: Velocities, shape ``(T, N, 2)``; 0 after a particle's contact (it is frozen).
        s: Obstacle distance ``s = ‖x − c‖ − R``, shape ``(T, N)``.
        sd: Its rate ``ṡ``, shape ``(T, N)``.
        energy: ``V = ½ε‖ẋ‖² + ½gṡ² + Φ_o`` (+ the attractor's ``½ẋᵀMẋ + Φ``), ``(T, N)``.
        contact_time: Time each particle reached ``s ≤ s_min`` (``inf``: never), ``(N,)``.
        steps: Accepted integrator steps.
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    s: np.ndarray
    sd: np.ndarray
    energy: np.ndarray
    contact_time: np.ndarray
    steps: int


def fan_initial_state(config: Particle2DConfig) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of the fan, each of shape ``(N, 2)``.

    Args:
        config: The parameters.
    """
    n = config.n_rays
    angles = config.fan_center_angle + np.linspace(-config.fan_half_angle, config.fan_half_angle, n)
    x0 = np.tile(np.asarray(config.start, float), (n, 1))
    v0 = config.speed * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return x0, v0


class ParticleFan:
    """The batched 2-D tree of one variant: ``N`` particles on a root ``q ∈ R^{2N}``.

    Tree: root → ``points`` (``AffineMap`` selecting the ``N`` points; leaf ``[0, εI]``)
    → ``obstacle`` (``SphereDistanceMap``, ``N`` distances) and optionally ``goal``
    (``TargetOffsetMap``, ``N`` offsets).

    Args:
        config: The parameters.
        variant: The panel.
        n: Number of particles.
    """

    def __init__(self, config: Particle2DConfig, variant: FanVariant, n: int) -> None:
        self.config, self.variant, self.n = config, variant, n
        alpha = config.alpha if variant.barrier else 0.0
        kwargs = dict(
            influence_radius=config.r_w,
            speed_scale=config.sigma,
            repulsion=alpha,
            damping=config.eta,
            distance_floor=config.s_min,
        )
        if variant.obstacle == "velocity_free":
            self.obstacle = VelocityFreeCollisionRmp(**kwargs)
        elif variant.curvature:
            self.obstacle = D3CollisionRmp(**kwargs)
        else:
            self.obstacle = CurvatureFreeCollisionRmp(**kwargs)
        self.regularizer = ConstantMetricRmp(2, config.epsilon)
        self.attractor = None
        if variant.attractor:
            attractor_cls = AttractorRmp if variant.curvature else CurvatureFreeAttractorRmp
            self.attractor = attractor_cls(
                2,
                gain=config.gain,
                damping=config.damping,
                sharpness=config.attractor_eta,
                weight_goal=config.w_u,
                weight_far=config.w_l,
                blend_length=config.attractor_sigma,
                metric=config.metric,
            )
        select = np.zeros((n, 2, 2 * n))
        for i in range(n):
            select[i, :, 2 * i : 2 * i + 2] = np.eye(2)
        self.root = RmpRoot(2 * n)
        points = self.root.add_child("points", AffineMap(select), self.regularizer)
        distance = SphereDistanceMap(np.atleast_2d(config.center), np.array([config.radius]))
        points.add_child(
            "obstacle", distance if variant.keeps_jdot else DroppedJdotMap(distance), self.obstacle
        )
        if self.attractor is not None:
            goals = np.tile(np.asarray(config.goal, float), (n, 1))
            points.add_child("goal", TargetOffsetMap(goals), self.attractor)

    def rhs(self, y: np.ndarray) -> np.ndarray:
        """``(q, q̇) -> (q̇, q̈)`` with ``q̈`` the root's resolved acceleration.

        Args:
            y: The stacked state ``(q, q̇)``, shape ``(4N,)``.
        """
        n2 = 2 * self.n
        return np.concatenate([y[n2:], self.root.solve(y[:n2], y[n2:]).qdd])

    def distance(self, x: np.ndarray, xd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The obstacle distance ``s`` and its rate ``ṡ``.

        Args:
            x: Positions, shape ``(..., 2)``.
            xd: Velocities, shape ``(..., 2)``.
        """
        delta = x - np.asarray(self.config.center, float)
        r = np.linalg.norm(delta, axis=-1)
        return r - self.config.radius, np.sum(delta * xd, axis=-1) / r

    def energy(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """The GDS energy ``V`` of every particle (see :class:`FanRun`), shape ``(N,)``.

        Args:
            x: Positions, shape ``(N, 2)``.
            xd: Velocities, shape ``(N, 2)``.
        """
        s, sd = self.distance(x, xd)
        V = self.regularizer.energy(xd) + self.obstacle.energy(s[:, None], sd[:, None])
        if self.attractor is not None:
            offset = x - np.asarray(self.config.goal, float)
            M = self.attractor.metric(offset)
            V = V + 0.5 * np.einsum("ki,kij,kj->k", xd, M, xd) + self.attractor.potential(offset)
        return V


def simulate_fan(
    config: Particle2DConfig,
    name: str,
    quiet: bool = True,
    n: int | None = None,
    progress: str | None = None,
) -> FanRun:
    """Integrates the fan of one variant; particles in contact are frozen.

    Args:
        config: The parameters.
        name: A key of :data:`FAN_VARIANTS`.
        quiet: No progress bar.
        n: Only the first ``n`` rays of the fan (default: all).
        progress: The progress bar's label (default: ``name``).

    Returns:
        The :class:`FanRun`.
    """
    x0, v0 = fan_initial_state(config)
    if n is not None:
        x0, v0 = x0[:n], v0[:n]
    n = x0.shape[0]
    fan = ParticleFan(config, FAN_VARIANTS[name], n)

    def freeze(y: np.ndarray) -> np.ndarray:
        s, _ = fan.distance(y[: 2 * n].reshape(n, 2), y[2 * n :].reshape(n, 2))
        mask = np.repeat(s <= config.s_min, 2)
        return np.concatenate([mask, mask])

    t_out = np.linspace(0.0, config.t_end, int(round(config.t_end / config.dt_out)) + 1)
    traj = integrate(
        fan.rhs,
        np.concatenate([x0.reshape(-1), v0.reshape(-1)]),
        t_out,
        rtol=config.rtol,
        atol=config.atol,
        freeze=freeze,
        progress=None if quiet else (progress or name),
    )
    x = traj.y[:, : 2 * n].reshape(-1, n, 2)
    xd = traj.y[:, 2 * n :].reshape(-1, n, 2).copy()
    contact = traj.frozen_at[: 2 * n : 2]
    energy = np.stack([fan.energy(xi, vi) for xi, vi in zip(x, xd, strict=True)])
    xd[t_out[:, None] > contact[None, :]] = 0.0  # a particle in contact has stopped
    s, sd = fan.distance(x, xd)
    return FanRun(name, t_out, x, xd, s, sd, energy, contact, traj.steps)


def break_free_config(config: Particle2DConfig) -> Particle2DConfig:
    """The "breaking free" scene: ``config`` with the fan started next to the obstacle.

    The particles start at ``s = 0.1`` on the obstacle's goal-far side with a fan of
    velocity directions spanning from "into the obstacle" to "away from it" (speed 1),
    and the goal lies away from the obstacle; everything else is ``config``'s.

    Args:
        config: The base parameters.
    """
    return replace(
        config,
        start=(config.center[0] - config.radius - 0.1, config.center[1]),
        goal=(config.center[0] - 3.0, config.center[1] + 1.0),
        speed=1.0,
        fan_center_angle=float(np.pi / 2),
        fan_half_angle=float(np.pi / 2),
        t_end=8.0,
    )


#: The variants run in the :func:`break_free_config` scene.
BREAK_FREE_VARIANTS = ("attractor", "attractor_velocity_free")


def _before_contact(run: FanRun) -> np.ndarray:
    """``(T, N)`` mask of the samples before each particle's contact."""
    return run.t[:, None] < run.contact_time[None, :]


def min_distance(run: FanRun) -> np.ndarray:
    """Per particle, the smallest obstacle distance reached, shape ``(N,)``.

    Args:
        run: The fan.
    """
    return np.min(run.s, axis=0)


def energy_drift(run: FanRun) -> np.ndarray:
    """Per particle, ``max |V(t) − V(0)| / V(0)`` over the times before contact, ``(N,)``.

    Args:
        run: The fan.
    """
    dev = np.where(_before_contact(run), np.abs(run.energy - run.energy[:1]), 0.0)
    return np.max(dev, axis=0) / np.abs(run.energy[0])


def energy_ratio(run: FanRun) -> np.ndarray:
    """Per particle, ``max_t V(t) / V(0)`` over the times before contact, ``(N,)``.

    Args:
        run: The fan.
    """
    ratio = np.where(_before_contact(run), run.energy / run.energy[:1], 0.0)
    return np.max(ratio, axis=0)


def contact_incidence(run: FanRun) -> np.ndarray:
    """Per particle, ``|ṡ|/‖ẋ‖`` at the last sample before contact (``nan``: no contact).

    1 is a head-on impact, 0 an impact tangent to the obstacle's isocontours.

    Args:
        run: The fan.
    """
    out = np.full(run.contact_time.shape, np.nan)
    for k in np.nonzero(np.isfinite(run.contact_time))[0]:
        i = max(int(np.searchsorted(run.t, run.contact_time[k])) - 1, 0)
        out[k] = abs(run.sd[i, k]) / max(float(np.linalg.norm(run.xd[i, k])), 1e-300)
    return out


def oscillation(run: FanRun, r_w: float) -> tuple[np.ndarray, np.ndarray]:
    """Per particle, sign changes and total variation of ``ṡ`` while ``s < r_w``.

    Counted on the output samples; a sample pair counts when both samples are inside
    the obstacle's radius of action (and before contact).

    Args:
        run: The fan.
        r_w: The radius of action.

    Returns:
        ``(sign_changes, total_variation)``, each of shape ``(N,)``.
    """
    free = _before_contact(run)
    near = (run.s[:-1] < r_w) & (run.s[1:] < r_w) & free[1:]
    flips = near & (np.sign(run.sd[:-1]) * np.sign(run.sd[1:]) < 0)
    tv = np.where(near, np.abs(np.diff(run.sd, axis=0)), 0.0)
    return np.sum(flips, axis=0), np.sum(tv, axis=0)


def time_near_obstacle(run: FanRun, r_w: float) -> np.ndarray:
    """Per particle, the time spent with ``s < r_w`` before contact, shape ``(N,)``.

    Args:
        run: The fan.
        r_w: The radius of action.
    """
    near = (run.s < r_w) & _before_contact(run)
    return np.sum(near[1:] & near[:-1], axis=0) * np.diff(run.t[:2])[0]


def goal_distance(run: FanRun, goal: tuple[float, float]) -> np.ndarray:
    """Per particle, the distance to the goal at the final time, shape ``(N,)``.

    Args:
        run: The fan.
        goal: The goal.
    """
    return np.linalg.norm(run.x[-1] - np.asarray(goal, float), axis=-1)


def time_to_goal(run: FanRun, goal: tuple[float, float], tolerance: float = 0.01) -> np.ndarray:
    """Per particle, the first time within ``tolerance`` of the goal (``inf``: never).

    Args:
        run: The fan.
        goal: The goal.
        tolerance: The distance [m].
    """
    d = np.linalg.norm(run.x - np.asarray(goal, float), axis=-1)  # (T, N)
    inside = d < tolerance
    first = np.argmax(inside, axis=0)
    return np.where(inside.any(axis=0), run.t[first], np.inf)


def path_length(run: FanRun) -> np.ndarray:
    """Per particle, ``∫‖ẋ‖dt`` (trapezoid on the samples), shape ``(N,)``.

    Args:
        run: The fan.
    """
    speed = np.linalg.norm(run.xd, axis=-1)
    return np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(run.t)[:, None], axis=0)


def _finite_or_none(values: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]


def summarize_fan(run: FanRun, config: Particle2DConfig) -> dict[str, object]:
    """The measured numbers of one Fig. 3 panel as a JSON-ready dict (per-particle lists).

    Args:
        run: The fan.
        config: The parameters it was run with.
    """
    flips, tv = oscillation(run, config.r_w)
    out: dict[str, object] = {
        "min_distance": min_distance(run).tolist(),
        "contacts": int(np.sum(np.isfinite(run.contact_time))),
        "contact_incidence": _finite_or_none(contact_incidence(run)),
        "energy_drift": energy_drift(run).tolist(),
        "energy_ratio_max": energy_ratio(run).tolist(),
        "sign_changes_near_obstacle": flips.tolist(),
        "total_variation_sd_near_obstacle": tv.tolist(),
        "time_near_obstacle": time_near_obstacle(run, config.r_w).tolist(),
        "path_length": path_length(run).tolist(),
        "steps": run.steps,
    }
    if FAN_VARIANTS[run.name].attractor:
        out["final_goal_distance"] = goal_distance(run, config.goal).tolist()
        out["time_to_goal_1cm"] = _finite_or_none(time_to_goal(run, config.goal))
    return out
