"""The benchmark's Fig. 4: one bar panel per measure, the controllers in the paper's order."""

from __future__ import annotations

from pathlib import Path

from rmp_drake.benchmark.store import MEASURES

#: Bar colours: RMPflow, then PF-basic and PF-nonlinear from light (no scaling) to dark.
_COLOURS = {
    "rmpflow": "#2b8a3e",
    "pf_basic": "#a5d8ff",
    "pf_basic_low": "#74c0fc",
    "pf_basic_med": "#339af0",
    "pf_basic_high": "#1864ab",
    "pf_nonlinear": "#ffd8a8",
    "pf_nonlinear_low": "#ffa94d",
    "pf_nonlinear_med": "#f76707",
    "pf_nonlinear_high": "#a61e4d",
    "drake_diffik": "#868e96",
}


def plot_fig4(summary: dict, path: Path | str, title: str = "") -> Path:
    """Draws the five measures of :func:`~rmp_drake.benchmark.store.summarize` as bars
    (mean) with error bars (one standard deviation), one panel per measure.

    Args:
        summary: Per-controller statistics, in plotting order.
        path: The PNG to write.
        title: Figure title (e.g. the run's trial count).

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary)
    fig, axes = plt.subplots(1, len(MEASURES), figsize=(3.2 * len(MEASURES), 3.8))
    for ax, (key, (label, unit)) in zip(axes, MEASURES.items(), strict=True):
        means = [summary[n][key]["mean"] for n in names]
        stds = [summary[n][key]["std"] for n in names]
        x = range(len(names))
        ax.bar(
            x,
            means,
            yerr=stds,
            capsize=2,
            color=[_COLOURS.get(n, "0.6") for n in names],
            edgecolor="0.2",
            linewidth=0.5,
        )
        ax.set_title(label, fontsize=10)
        ax.set_ylabel(unit, fontsize=8)
        ax.set_xticks(list(x))
        ax.set_xticklabels([summary[n]["label"] for n in names], rotation=70, fontsize=7)
        ax.set_ylim(bottom=0)
        ax.grid(axis="y", alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
