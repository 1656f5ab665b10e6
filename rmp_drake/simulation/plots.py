"""PNG plots of a YuMi run: joints against limits, obstacle distance, end-effector errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_plots(result, plant, out_dir: Path) -> list[Path]:
    """Writes ``joints.png``, ``distance.png`` and ``errors.png`` into ``out_dir``.

    Args:
        result: A :class:`rmp_drake.simulation.runner.DemoResult`.
        plant: The plant (for joint names and limits).
        out_dir: The output folder.

    Returns:
        The paths written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rmp_drake.yumi.model import YUMI_POSITION_NAMES

    t = result.times
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    paths = []

    fig, axes = plt.subplots(7, 2, figsize=(11, 13), sharex=True)
    for i, name in enumerate(YUMI_POSITION_NAMES):
        ax = axes[i % 7, i // 7]
        ax.plot(t, result.q[:, i], lw=1.2)
        ax.axhline(lower[i], color="r", ls="--", lw=0.8)
        ax.axhline(upper[i], color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"{name}\n[rad]", fontsize=7)
        ax.tick_params(labelsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle("Joint positions (solid) and position limits (dashed)")
    fig.tight_layout()
    paths.append(out_dir / "joints.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, 1000 * result.min_distance, label="robot–obstacle")
    clearance = getattr(result, "clearance", None)
    if clearance is not None:
        ax.plot(t, 1000 * clearance.series("robot–robot"), lw=1.0, label="robot–robot")
        ax.axhline(1000 * clearance.margin, color="orange", ls="--", lw=0.8, label="margin")
        ax.legend(fontsize=7)
    ax.axhline(0, color="r", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("min signed distance [mm]")
    ax.set_title("Smallest signed distance of the link collision geometry (exact)")
    fig.tight_layout()
    paths.append(out_dir / "distance.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    fig, (ax_p, ax_a) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, e in result.errors.items():
        mask = ~np.isnan(e[:, 0])
        ax_p.semilogy(t[mask], 1000 * np.maximum(e[mask, 0], 1e-6), label=name)
        ax_a.plot(t[mask], np.degrees(e[mask, 1]), label=name)
    ax_p.axhline(10, color="k", ls=":", lw=0.8)
    ax_a.axhline(5, color="k", ls=":", lw=0.8)
    ax_p.set_ylabel("TCP position error [mm]")
    ax_a.set_ylabel("orientation error [deg]")
    ax_a.set_xlabel("time [s]")
    ax_p.legend(fontsize=7)
    fig.tight_layout()
    paths.append(out_dir / "errors.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths
