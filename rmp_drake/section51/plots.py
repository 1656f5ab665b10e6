"""Figures 2 and 3 of the Section 5.1 demonstrations (matplotlib, written as PNG)."""

from __future__ import annotations

import numpy as np

from rmp_drake.section51.barrier_1d import (
    BARRIER_VARIANTS,
    Barrier1DResult,
)
from rmp_drake.section51.particle_2d import (
    BREAK_FREE_VARIANTS,
    FAN_VARIANTS,
    FanRun,
    FanVariant,
    Particle2DConfig,
    _before_contact,
    break_free_config,
    oscillation,
    summarize_fan,
    time_near_obstacle,
    time_to_goal,
)


def plot_barrier_1d(result: Barrier1DResult, path: str) -> None:
    """Writes Fig. 2: ``z(t)`` and ``V(t)`` of the three resolutions against the leaf.

    Args:
        result: The 1-D experiment.
        path: The PNG to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    titles = {
        "with_jdot": "(a) pullback with $\\dot J\\dot q$",
        "without_jdot": "(b) without $\\dot J\\dot q$",
        "without_jdot_damped": "(c) without $\\dot J\\dot q$, damping $-c_d\\dot z|\\dot z|$",
    }
    fig, axes = plt.subplots(2, 3, figsize=(14, 7), sharex=True)
    leaf = result.leaf
    v_all = np.concatenate([leaf.V] + [run.V for run in result.runs.values()])
    v_lim = (0.5 * float(np.min(v_all)), 2.0 * float(np.max(v_all)))
    for col, name in enumerate(BARRIER_VARIANTS):
        run = result.runs[name]
        ax = axes[0, col]
        ax.plot(leaf.t, leaf.z, "k--", lw=2.5, label="designed leaf (integrated in z)")
        ax.plot(run.t, run.z, "C0", lw=1.2, label="root resolution, z = ψ(q)")
        ax.axhline(0.0, color="C3", lw=1, label="barrier z = 0")
        ax.set_title(f"{titles[name]}\nmax|z − z_leaf| = {result.deviation(name):.2g}")
        ax.set_ylabel("z")
        ax.set_ylim(-0.05, max(2.5, 1.05 * float(np.max(run.z))))
        if col == 0:
            ax.legend(loc="upper right", fontsize=8)
        ax = axes[1, col]
        ax.semilogy(leaf.t, leaf.V, "k--", lw=2.5, label="leaf")
        ax.semilogy(run.t, run.V, "C0", lw=1.2, label="root resolution")
        ax.set_ylim(*v_lim)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("leaf energy V(z, ż)")
        apex = result.apex_energies(name)
        ax.set_title("V at start and apexes: " + ", ".join(f"{v:.2f}" for v in apex), fontsize=9)
        if col == 0:
            ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(
        "Fig. 2 — 1-D barrier on z = ln(1+q): barrier RMP (w = z⁻⁴, Φ = ½αw²) + constant "
        "pull, resolved at the root q"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_obstacle(ax, config: Particle2DConfig) -> None:
    theta = np.linspace(0, 2 * np.pi, 200)
    c = np.asarray(config.center, float)
    ax.fill(c[0] + config.radius * np.cos(theta), c[1] + config.radius * np.sin(theta), "0.8")
    r = config.radius + config.r_w
    ax.plot(c[0] + r * np.cos(theta), c[1] + r * np.sin(theta), ":", color="0.5", lw=1)


def _draw_fan(ax, run: FanRun, style: dict | None = None) -> None:
    for i in range(run.x.shape[1]):
        live = run.t <= run.contact_time[i]
        ax.plot(run.x[live, i, 0], run.x[live, i, 1], lw=1, **(style or {}))
        if np.isfinite(run.contact_time[i]):
            xc = run.x[live, i][-1]
            ax.plot(xc[0], xc[1], "rx", ms=6)


def _fan_panel(ax, run: FanRun, variant: FanVariant, config: Particle2DConfig) -> None:
    """One variant's fan of rays with its summary (contacts, distances, goal or energy,
    oscillation near the obstacle)."""
    _draw_obstacle(ax, config)
    _draw_fan(ax, run)
    ax.plot(*config.start, "ko", ms=5)
    summary = summarize_fan(run, config)
    n = run.x.shape[1]
    text = f"contacts {summary['contacts']}/{n}, min s {min(summary['min_distance']):.2g}"
    if variant.attractor:
        ax.plot(*config.goal, "k*", ms=12)
        text += f"\nmax final goal dist {max(summary['final_goal_distance']):.1e}"
        ttg = np.asarray(time_to_goal(run, config.goal))
        text += f", mean t(1 cm) {np.mean(ttg):.2f} s"
    else:
        text += f"\nmax V/V(0) {max(summary['energy_ratio_max']):.3g}"
    flips, tv = oscillation(run, config.r_w)
    text += f"\nnear obstacle: ṡ sign changes {int(np.sum(flips))}, TV(ṡ) {np.sum(tv):.0f}"
    ax.set_title(variant.title, fontsize=10)
    ax.text(0.02, 0.02, text, transform=ax.transAxes, fontsize=7.5, va="bottom")
    ax.set_aspect("equal")
    ax.set_xlim(-3.5, 3.5)
    ax.set_ylim(-3.0, 3.0)


def _break_free_panel(ax, config: Particle2DConfig, break_free: dict[str, FanRun]) -> None:
    """The break-free scene: the D.3 and the velocity-free metric side by side."""
    ax.axis("on")
    scene = break_free_config(config)
    _draw_obstacle(ax, scene)
    labels = []
    for name, color in zip(BREAK_FREE_VARIANTS, ("C0", "C3"), strict=True):
        run = break_free[name]
        _draw_fan(ax, run, dict(color=color))
        ttg = time_to_goal(run, scene.goal)
        near = time_near_obstacle(run, scene.r_w)
        labels.append(
            f"{'D.3 g=w u(ṡ)' if name == 'attractor' else 'velocity-free g=w'}: "
            f"t(1 cm) {np.mean(ttg):.2f} s, t(s<r_w) {np.mean(near):.2f} s"
        )
    ax.plot(*scene.start, "ko", ms=5)
    ax.plot(*scene.goal, "k*", ms=12)
    ax.set_title("(v') breaking free: blue D.3, red velocity-free", fontsize=10)
    ax.text(0.02, 0.02, "\n".join(labels), transform=ax.transAxes, fontsize=7.5)
    ax.set_aspect("equal")
    ax.set_xlim(-4.0, 1.5)
    ax.set_ylim(-2.0, 2.5)


def _distance_rate_panel(ax, runs: dict[str, FanRun], config: Particle2DConfig) -> None:
    """(iii) against (iv): the obstacle distance rate of the middle ray near the obstacle."""
    ax.axis("on")
    k = runs["attractor"].x.shape[1] // 2
    for name, color in (("attractor", "C0"), ("attractor_no_curvature", "C3")):
        run = runs[name]
        near = run.s[:, k] < config.r_w
        ax.plot(run.t, np.where(near, run.sd[:, k], np.nan), color=color, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"ṡ while s < r_w (ray {k})")
    ax.set_title("(iii) vs (iv): obstacle distance rate", fontsize=10)
    ax.legend(fontsize=8)


def _energy_panel(ax, runs: dict[str, FanRun]) -> None:
    """The GDS energy ratio ``V(t)/V(0)`` of every ray, with and without curvature."""
    ax.axis("on")
    for name, color in (
        ("curvature_only", "C2"),
        ("curvature_barrier", "C0"),
        ("barrier_no_curvature", "C3"),
    ):
        if name not in runs:
            continue
        run = runs[name]
        ratio = np.where(_before_contact(run), run.energy / run.energy[:1], np.nan)
        ax.semilogy(run.t, ratio, color=color, lw=0.8)
        ax.plot([], [], color=color, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V(t) / V(0), every ray")
    ax.set_title("GDS energy: conserved with curvature, not without", fontsize=10)
    ax.legend(fontsize=8)


def plot_particle_2d(
    runs: dict[str, FanRun],
    config: Particle2DConfig,
    path: str,
    break_free: dict[str, FanRun] | None = None,
) -> None:
    """Writes Fig. 3: a panel per variant, the break-free scene and two time series.

    Args:
        runs: Fan runs by variant name (keys of :data:`FAN_VARIANTS`).
        config: The parameters.
        path: The PNG to write.
        break_free: Optional runs of :data:`BREAK_FREE_VARIANTS` in the
            :func:`break_free_config` scene.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in FAN_VARIANTS if n in runs]
    cols = 4
    rows = int(np.ceil(len(names) / cols)) + 1
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.0 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        _fan_panel(ax, runs[name], FAN_VARIANTS[name], config)
    extra = list(axes.flat)[len(names) :]
    for ax in extra:
        ax.axis("off")
    if break_free is not None and extra:
        _break_free_panel(extra[0], config, break_free)
    if len(extra) > 1 and "attractor" in runs and "attractor_no_curvature" in runs:
        _distance_rate_panel(extra[1], runs, config)
    if len(extra) > 2:
        _energy_panel(extra[2], runs)
    fig.suptitle(
        "Fig. 3 — 2-D particle, one obstacle, D.3 collision RMP g = w(s)u(ṡ) "
        f"(+ regularizer [0, {config.epsilon:g} I]); x: contact (s ≤ s_min)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
