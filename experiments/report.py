"""`gtamp report RESULTS_DIR`: one report of every results file under a folder — runs (`runs.jsonl`) and
sweeps (`runs/*.json`), finished or partial.

Rows are grouped by problem, method and swept setting: a markdown table of the final best value (or
return) as mean ± 95% CI with the run count, the best setting of each method on each problem, and one
plot panel per problem of the best-so-far curves (mean and band across seeds; each method at its best
setting) against evaluations or simulations. Writes `report.md` and `report.png` into the folder and
prints the markdown. Files that do not parse are named on stderr and left out.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from experiments import plots, results
from experiments.config import ConfigError

__all__ = ["collect", "main_report", "render"]


def _problem(row: dict) -> str:
    if "objective" in row:
        return f"{row['objective']}-{row['dim']}"
    p = row.get("problem", {})
    domain = p.get("domain", "synthetic")
    if domain in ("gtamp", "spec"):
        return Path(p.get("spec", domain)).stem
    if domain == "packing":
        return f"packing ({p.get('layout', 'reference')})"
    if domain == "fetching":
        return f"fetching ({Path(p.get('spec', 'fetching')).stem})"
    return f"{p.get('objective', '?')}-{p.get('dim', '?')}, horizon {p.get('horizon', '?')}"


def _score(row: dict) -> float:
    return float(row["best_y"] if "best_y" in row else row["best_return"])


def _setting(row: dict) -> str:
    s = row.get("setting") or {}
    return ", ".join(f"{k}={v}" for k, v in s.items()) or "—"


def collect(folder: Path, warn=lambda m: print(m, file=sys.stderr)) -> list[dict]:
    """Every usable row under `folder`; unreadable files and rows are named through `warn`."""
    rows = []
    for path in sorted(folder.rglob("runs.jsonl")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                rows.append(_usable(json.loads(line)))
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
                warn(f"report: {path} line {i} is not a results row ({type(err).__name__}); left out")
    for path in sorted(folder.rglob("runs/*.json")):
        try:
            rows.append(_usable(json.loads(path.read_text())))
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as err:
            warn(f"report: {path} is not a results file ({type(err).__name__}); left out")
    return rows


def _usable(row) -> dict:
    if not isinstance(row, dict):
        raise TypeError("not a table")
    _score(row), row["method"], row["history"], _problem(row)
    return row


def render(rows: list[dict]) -> tuple[str, list[tuple[str, list[dict]]]]:
    """The markdown report and, per problem, the rows of each method's best setting (for the plot)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((_problem(r), r["method"], _setting(r)), []).append(r)
    lines = ["| problem | method | setting | runs | final best (mean ± 95% CI) |", "|---|---|---|---|---|"]
    best: dict = {}
    for (problem, method, setting), mine in sorted(groups.items(), key=lambda kv: kv[0]):
        mean, half = results.mean_ci([_score(r) for r in mine])
        lines.append(f"| {problem} | {method} | {setting} | {len(mine)} | {results.cell([_score(r) for r in mine])} |")
        if (problem, method) not in best or mean > best[(problem, method)][0]:
            best[(problem, method)] = (mean, half, setting, mine)
    lines += [
        "",
        "Best setting per method (highest mean):",
        "",
        "| problem | method | best setting | final best |",
        "|---|---|---|---|",
    ]
    panels: dict = {}
    for (problem, method), (_mean, _half, setting, mine) in best.items():
        lines.append(f"| {problem} | {method} | {setting} | {results.cell([_score(r) for r in mine])} |")
        panels.setdefault(problem, []).extend(
            {**r, "label": f"{method} ({setting})" if setting != "—" else method} for r in mine
        )
    return "\n".join(lines), list(panels.items())


def main_report(folder: str) -> int:
    root = Path(folder)
    if not root.is_dir():
        raise ConfigError(f"report: no such results folder {folder!r}")
    rows = collect(root)
    if not rows:
        raise ConfigError(f"report: no results rows under {folder!r} (runs.jsonl or runs/*.json)")
    text, panels = render(rows)
    cols = min(3, len(panels))
    fig, axes = plots.plt.subplots(
        math.ceil(len(panels) / cols),
        cols,
        figsize=(5.2 * cols, 3.8 * math.ceil(len(panels) / cols)),
        dpi=100,
        squeeze=False,
    )
    for ax, (problem, mine) in zip(axes.ravel(), panels, strict=True):
        plots.draw(ax, mine, label_of=lambda r: r["label"])
        ax.set_title(problem)
        ax.set_xlabel("simulations" if "curve_at" in mine[0] else "evaluations")
        ax.set_ylabel("best so far")
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    plots.save(fig, root / "report.png")
    tmp = root / ".report.md.tmp"
    tmp.write_text(text + "\n")
    tmp.replace(root / "report.md")
    print(text)
    print(f"report: {root / 'report.md'}")
    print(f"plot: {root / 'report.png'}")
    return 0
