"""Section 5.1 demonstrations: why the ``J̇ẋ`` term and the curvature terms matter.

Two numerical experiments on the pure-numpy core (docs/math.md §1, §2, §5.1–5.3; the
paper's Section 5.1), each a library function returning numbers,
a plotting function writing a PNG, and :func:`run_section51` running both at figure
settings (the ``rmp-drake demo2d`` subcommand and ``python sims/section51.py``).

**1-D barrier (Fig. 2).** Root ``q > −1``, task ``z = ψ(q) = ln(1 + q)`` (monotone,
concave; ``ψ″/ψ′² = −1``, so ``J̇q̇ = ψ″q̇² = −ż²`` exactly). The designed leaf on ``z``
is the Section 3.6 barrier :class:`~rmp_drake.core.leaves.collision.BarrierCollisionRmp`
(barrier at ``z = 0``, ``η = 0``) plus a constant pull toward it
(:class:`ConstantPullRmp`, a GDS with ``G = m_p``, ``Φ = m_p c z``): an undamped
"bouncing ball" whose energy ``V = ½ g ż² + Φ_b + ½ m_p ż² + m_p c z`` is conserved.
It is resolved in the root three ways:

- ``with_jdot``: the core tree as is. ``z̈ = J q̈ + J̇q̇ = f/M`` — the leaf exactly.
- ``without_jdot``: the same tree with every map wrapped in :class:`DroppedJdotMap`, so
  the pullback drops ``−M J̇ẋ``. Then ``z̈ = f/M − ż²``, and ``V̇ = −M ż³``: energy enters
  on every approach (``ż < 0``), where the barrier's metric ``M = w(ε + 2ż²) + m_p`` is
  large, and leaves on the recession, where ``M = wε + m_p`` is small — the bounces grow.
- ``without_jdot_damped``: as ``without_jdot`` plus :class:`NonlinearDampingRmp`, the
  force ``−c_d M ż|ż|`` (a damping *acceleration* ``−c_d ż|ż|``). Then
  ``V̇ = −M ż²|ż| (sign ż + c_d) ≤ 0`` for ``c_d ≥ 1``: stable, but not the leaf.

The "designed leaf behaviour" is the leaf's own ODE ``z̈ = f(z, ż)/M(z, ż)`` integrated
in ``z``.

**2-D particle (Fig. 3).** A point ``x ∈ R²`` (the root), one circular obstacle seen
through :class:`~rmp_drake.core.task_map.SphereDistanceMap` with the Appendix D.3
velocity-dependent collision RMP
(:class:`~rmp_drake.core.leaves.collision.D3CollisionRmp`, ``g = w(s)u(ṡ)``),
optionally an :class:`~rmp_drake.core.leaves.attractor.AttractorRmp`, and always a
constant isotropic metric leaf ``[0, εI]`` (:class:`ConstantMetricRmp`): with only the
1-D obstacle leaf the root metric ``g nnᵀ`` is rank-1 (and zero when moving away), so
the regularizer makes the root non-singular. It is a GDS ``(εI, εI, 0, 0)``, so the
Theorem 1 conclusions still hold. The variants are the :data:`FAN_VARIANTS`.

"Curvature ignored" means what it means at the root (Theorem 1): the root of the full
tree is the structured GDS ``(G + Ξ_G) ẍ + η_{G;S} = −∇Φ − Bẋ`` with
``η_{G;S} = Jᵀ(ξ_g + (g + Ξ_g) J̇ẋ)``. Ignoring curvature drops every curvature term,
``Ξ``, ``ξ`` *and* the map's ``J̇ẋ``, leaving ``G ẍ = −∇Φ − Bẋ`` (operational-space
practice, docs/math.md §6 PF-nonlinear): the obstacle leaf becomes
:class:`CurvatureFreeCollisionRmp` behind a :class:`DroppedJdotMap`, the attractor drops ``ξ_M``
(:class:`CurvatureFreeAttractorRmp`; its map ``x − x_goal`` is affine, ``J̇ẋ = 0``). With
neither curvature nor barrier the root force is 0, so the particle moves in straight lines.

**Batching.** The ``N`` particles of a fan are simulated as *one* tree on
``q ∈ R^{2N}``: an :class:`~rmp_drake.core.task_map.AffineMap` node selects the ``N``
points (``N`` instances of ``R²``), the obstacle and goal nodes hold ``N`` instances
each. The root metric is block-diagonal, so the resolve decouples exactly (its
pseudo-inverse cut-off is relative to the largest eigenvalue over all blocks, ~1e-12,
never reached here); a test checks the batched fan against one tree per particle.

**Integration.** :func:`integrate` is an adaptive Dormand–Prince 5(4) integrator
(local error per step ``≤ atol + rtol·|y|`` in RMS norm) that lands exactly on the
output times and can freeze state components (a particle that touches the obstacle,
``s ≤ s_min`` of the leaf, where the leaf's metric is frozen and the model ends).
Tolerances of each experiment are fields of its config (figure settings: ``rtol = 1e-10``
in 1-D, ``1e-9`` in 2-D).

**Modules.** :mod:`.integrator` (the integrator), :mod:`.pieces` (the map and leaf both
experiments use), :mod:`.barrier_1d` (Fig. 2), :mod:`.particle_2d` (Fig. 3 and its
measures), :mod:`.plots` (the figures); this package runs both and re-exports their
public names.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field

import numpy as np

from rmp_drake.section51.barrier_1d import (
    BARRIER_VARIANTS,
    Barrier1D,
    Barrier1DConfig,
    Barrier1DResult,
    Barrier1DRun,
    ConstantPullRmp,
    NonlinearDampingRmp,
    log_task_map,
    simulate_barrier_1d,
    summarize_barrier_1d,
)
from rmp_drake.section51.integrator import (
    Trajectory,
    integrate,
)
from rmp_drake.section51.particle_2d import (
    BREAK_FREE_VARIANTS,
    FAN_VARIANTS,
    CurvatureFreeAttractorRmp,
    CurvatureFreeCollisionRmp,
    FanRun,
    FanVariant,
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
    path_length,
    simulate_fan,
    summarize_fan,
    time_near_obstacle,
    time_to_goal,
)
from rmp_drake.section51.pieces import (
    ConstantMetricRmp,
    DroppedJdotMap,
)
from rmp_drake.section51.plots import (
    plot_barrier_1d,
    plot_particle_2d,
)

__all__ = [
    "BARRIER_VARIANTS",
    "BREAK_FREE_VARIANTS",
    "Barrier1D",
    "Barrier1DConfig",
    "Barrier1DResult",
    "Barrier1DRun",
    "ConstantMetricRmp",
    "ConstantPullRmp",
    "CurvatureFreeAttractorRmp",
    "CurvatureFreeCollisionRmp",
    "DroppedJdotMap",
    "FAN_VARIANTS",
    "FanRun",
    "FanVariant",
    "NonlinearDampingRmp",
    "Particle2DConfig",
    "ParticleFan",
    "Section51Results",
    "Trajectory",
    "VelocityFreeCollisionRmp",
    "break_free_config",
    "compute_section51",
    "contact_incidence",
    "energy_drift",
    "energy_ratio",
    "fan_initial_state",
    "goal_distance",
    "integrate",
    "log_task_map",
    "min_distance",
    "oscillation",
    "path_length",
    "plot_barrier_1d",
    "plot_particle_2d",
    "run_section51",
    "simulate_barrier_1d",
    "simulate_fan",
    "summarize_barrier_1d",
    "summarize_fan",
    "time_near_obstacle",
    "time_to_goal",
]


@dataclass
class Section51Results:
    """Everything :func:`run_section51` computes.

    Attributes:
        barrier: The 1-D experiment.
        fan_config: The 2-D parameters.
        fans: The 2-D panels by variant name.
        break_free: The :data:`BREAK_FREE_VARIANTS` in the :func:`break_free_config` scene.
        summary: The measured numbers (as written to ``section51_numbers.json``).
    """

    barrier: Barrier1DResult
    fan_config: Particle2DConfig
    fans: dict[str, FanRun]
    break_free: dict[str, FanRun]
    summary: dict[str, object] = field(default_factory=dict)


def compute_section51(
    barrier_config: Barrier1DConfig | None = None,
    fan_config: Particle2DConfig | None = None,
    quiet: bool = True,
) -> Section51Results:
    """Runs both experiments and summarizes them.

    Args:
        barrier_config: 1-D parameters (default: figure settings).
        fan_config: 2-D parameters (default: figure settings).
        quiet: No progress bars.
    """
    barrier_config = barrier_config or Barrier1DConfig()
    fan_config = fan_config or Particle2DConfig()
    barrier = simulate_barrier_1d(barrier_config, quiet=quiet)
    fans = {name: simulate_fan(fan_config, name, quiet=quiet) for name in FAN_VARIANTS}
    scene = break_free_config(fan_config)
    free = {
        name: simulate_fan(scene, name, quiet=quiet, progress=f"break free: {name}")
        for name in BREAK_FREE_VARIANTS
    }
    summary = {
        "barrier_1d": {"config": asdict(barrier_config), **summarize_barrier_1d(barrier)},
        "particle_2d": {
            "config": asdict(fan_config),
            **{name: summarize_fan(run, fan_config) for name, run in fans.items()},
        },
        "break_free": {
            "config": asdict(scene),
            **{name: summarize_fan(run, scene) for name, run in free.items()},
        },
    }
    return Section51Results(barrier, fan_config, fans, free, summary)


def _print_summary(summary: dict) -> None:
    b = summary["barrier_1d"]
    print("1-D barrier (max |z − z_leaf|; leaf energy V at start and apexes):")
    for name in BARRIER_VARIANTS:
        row = b[name]
        print(
            f"  {name:22s} {row['max_deviation_from_leaf']:.3e}   V "
            + ", ".join(f"{v:.3f}" for v in row["apex_energies"])
        )
    for scene in ("particle_2d", "break_free"):
        print(f"2-D {scene}:")
        for name, row in summary[scene].items():
            if name == "config":
                continue
            flips = sum(row["sign_changes_near_obstacle"])
            tv = sum(row["total_variation_sd_near_obstacle"])
            line = (
                f"  {name:34s} contacts {row['contacts']:2d}  min s "
                f"{min(row['min_distance']):+.3e}  ṡ flips {flips:3d}  TV {tv:6.1f}  "
                f"V/V0 {max(row['energy_ratio_max']):.3g}"
            )
            if "final_goal_distance" in row:
                ttg = [np.inf if v is None else v for v in row["time_to_goal_1cm"]]
                line += f"  goal {max(row['final_goal_distance']):.1e}  t(1 cm) {np.mean(ttg):.2f}"
            print(line)


def run_section51(out_dir: str = "docs/figures", quiet: bool = False) -> int:
    """Runs the Section 5.1 demonstrations at figure settings and writes their outputs.

    Writes ``fig2_barrier_1d.png``, ``fig3_particle_2d.png`` and
    ``section51_numbers.json`` (every measured number) to ``out_dir`` and prints a
    short summary. Takes a few minutes on one core.

    Args:
        out_dir: Output folder (created if missing).
        quiet: No progress bars and no summary printout.

    Returns:
        The exit code, 0.
    """
    os.makedirs(out_dir, exist_ok=True)
    results = compute_section51(quiet=quiet)
    plot_barrier_1d(results.barrier, os.path.join(out_dir, "fig2_barrier_1d.png"))
    plot_particle_2d(
        results.fans,
        results.fan_config,
        os.path.join(out_dir, "fig3_particle_2d.png"),
        break_free=results.break_free,
    )
    with open(os.path.join(out_dir, "section51_numbers.json"), "w", encoding="utf-8") as handle:
        json.dump(results.summary, handle, indent=1)
    if not quiet:
        _print_summary(results.summary)
        print(f"wrote {out_dir}/fig2_barrier_1d.png, fig3_particle_2d.png, section51_numbers.json")
    return 0
