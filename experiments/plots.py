"""Best-so-far curves with 95% confidence bands across seeds."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402


def bands(histories: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean `[T]` and 95% half-width `[T]` across seeds `[S, T]`, ignoring −inf entries."""
    h = np.where(np.isfinite(histories), histories, np.nan)
    mean = np.nanmean(h, axis=0)
    n = np.sum(np.isfinite(h), axis=0)
    std = np.nanstd(h, axis=0, ddof=1) if h.shape[0] > 1 else np.zeros(h.shape[1])
    t = stats.t.ppf(0.975, np.maximum(n - 1, 1))
    return mean, np.where(n > 1, t * std / np.sqrt(np.maximum(n, 1)), 0.0)


def aligned(rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Runs' curves `[S, T]` on the union of their x (`curve_at`, else 1, 2, …): a run that stopped early
    (at its goal) holds its last value, and −inf stands before a run's first point."""
    xs = [np.asarray(r["curve_at"] if "curve_at" in r else np.arange(1, len(r["history"]) + 1)) for r in rows]
    x = np.unique(np.concatenate(xs))
    hist = []
    for at, r in zip(xs, rows, strict=True):
        h = np.asarray(r["history"], np.float64)
        i = np.searchsorted(at, x, side="right") - 1
        hist.append(np.where(i >= 0, h[np.maximum(i, 0)], -np.inf))
    return x, np.stack(hist)


def draw(ax, rows: list[dict], label_of=lambda r: r["method"]) -> None:
    """One mean curve with its band per label on `ax`; rows with `curve_at` are plotted at those x."""
    for label in dict.fromkeys(label_of(r) for r in rows):
        mine = [r for r in rows if label_of(r) == label]
        x, hist = aligned(mine)
        mean, half = bands(hist)
        ax.plot(x, mean, label=label)
        ax.fill_between(x, mean - half, mean + half, alpha=0.2)
    low, high = ax.get_ylim()
    if high - low > 1e3:
        ax.set_yscale("symlog", linthresh=1.0)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)


def save(fig, path: Path) -> None:
    """Write `fig` as PNG through a temporary file and a rename."""
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, format="png")
    plt.close(fig)
    tmp.replace(path)


def best_so_far(
    rows: list[dict], path: Path, title: str, xlabel: str = "evaluations", ylabel: str = "best value so far"
) -> None:
    """One curve with its band per method."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    draw(ax, rows)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    save(fig, path)
