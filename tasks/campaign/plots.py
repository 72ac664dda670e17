"""Campaign plots (matplotlib, headless): grasp success against pose error, error histograms, latency."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from binpick.tasks.campaign.atomic import write_atomically

ROTATION_BINS = (0.0, 2.0, 5.0, 10.0, 20.0, 45.0, 180.0)  # degrees
TRANSLATION_BINS = (0.0, 2.0, 5.0, 10.0, 20.0, 50.0, np.inf)  # millimetres
PLOT_FILES = ("success_vs_pose_error.png", "pose_error_histograms.png", "latency.png")


def _by_estimator(
    rows_by_estimator: dict[str, list[dict]], key: str
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per estimator: (errors, successes) of the attempts with an estimate."""
    out = {}
    for name, rows in rows_by_estimator.items():
        used = [r for r in rows if r.get("pose_errors")]
        out[name] = (
            np.array([r["pose_errors"][key] for r in used], dtype=float),
            np.array([bool(r.get("is_success")) for r in used], dtype=bool),
        )
    return out


def _binned_rate(
    errors: np.ndarray, successes: np.ndarray, bins: tuple[float, ...]
) -> tuple[list, list, list]:
    centres, rates, counts = [], [], []
    for k, (lo, hi) in enumerate(itertools.pairwise(bins)):
        inside = (errors >= lo) & (errors < hi)
        if inside.any():
            centres.append(k)
            rates.append(float(successes[inside].mean()))
            counts.append(int(inside.sum()))
    return centres, rates, counts


def write_plots(folder: Path, rows_by_estimator: dict[str, list[dict]]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = [folder / name for name in PLOT_FILES]
    # Success against pose error: the rate per error bin, one line per estimator.
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, bins, unit in (
        (axes[0], "rotation_deg", ROTATION_BINS, "deg"),
        (axes[1], "translation_mm", TRANSLATION_BINS, "mm"),
    ):
        for name, (errors, successes) in _by_estimator(rows_by_estimator, key).items():
            centres, rates, counts = _binned_rate(errors, successes, bins)
            ax.plot(centres, rates, marker="o", label=name)
            for x, y, n in zip(centres, rates, counts, strict=True):
                ax.annotate(
                    str(n), (x, y), textcoords="offset points", xytext=(0, 5), fontsize=7, ha="center"
                )
        labels = [f"{lo:g}-{hi:g}" if np.isfinite(hi) else f">{lo:g}" for lo, hi in itertools.pairwise(bins)]
        ax.set_xticks(range(len(labels)), labels)
        ax.set_xlabel(f"{key.split('_')[0]} error of the estimate ({unit})")
        ax.set_ylabel("grasp success rate")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.suptitle("Grasp success vs. pose error (numbers: attempts per bin)")
    fig.tight_layout()
    write_atomically(paths[0], lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, top, unit in (
        (axes[0], "rotation_deg", 90.0, "deg"),
        (axes[1], "translation_mm", 60.0, "mm"),
    ):
        for name, (errors, _) in _by_estimator(rows_by_estimator, key).items():
            if len(errors):
                ax.hist(np.clip(errors, 0, top), bins=30, range=(0, top), alpha=0.5, label=name)
        ax.set_xlabel(f"{key.split('_')[0]} error ({unit}, clipped at {top:g})")
        ax.set_ylabel("attempts")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.suptitle("Pose errors of the estimates the grasps were planned from")
    fig.tight_layout()
    write_atomically(paths[1], lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    names = list(rows_by_estimator)
    latencies = [
        [r["estimator_runtime"] for r in rows_by_estimator[n] if "estimator_runtime" in r] for n in names
    ]
    ax.boxplot([lat if lat else [0.0] for lat in latencies], showfliers=True)
    ax.set_xticks(range(1, len(names) + 1), names, rotation=20)
    ax.set_ylabel("estimator latency per attempt (s)")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    write_atomically(paths[2], lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)
    return paths
