"""Every VOOT preset and sequence search's default, run on a synthetic chain and on packing: what
`tests/data/presets.json` records, so a change to how the planners are configured replays them
draw for draw (`python tests/presets_replay.py` writes the file from the code at hand)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from envs.packing import Packing
from envs.synthetic import Synthetic
from gtamp_jax import sequence_search, voot

RECORD = Path(__file__).parent / "data" / "presets.json"
PRESETS = ("voot", "voot-reference", "pw-uct", "doot", "randdoot", "uniform-tree")
BUDGET = {"chain": 120, "packing": 40}


def problem(name: str):
    """The synthetic chain (Griewank, 3 dims, 3 steps) or a small tight packing (3 boxes, 2 a node)."""
    if name == "chain":
        return Synthetic("griewank", 3, horizon=3)
    return Packing("tight", num_big=0, num_small=3, per_node=2)


def outcome(result) -> dict:
    """What a search returns, to compare draw for draw: the plan, its return and the history."""
    return {
        "best_return": float(result.best_return),
        "best_plan": [np.asarray(k, np.float64).round(6).tolist() for k in result.best_plan],
        "history": np.asarray(result.history, np.float64).round(9).tolist(),
        "num_evaluations": int(result.num_evaluations),
        "kappa": np.asarray(result.tree.edge_kappa[: result.tree.num_edges], np.float64).round(5).tolist(),
    }


def run(name: str, planner: str) -> dict:
    p, budget = problem(name), BUDGET[name]
    if planner == "sequence":
        return outcome(sequence_search.search(p, budget, seed=3))
    batch = 4 if name == "chain" else 1
    return outcome(voot.search(p, budget, seed=3, config=voot.preset(planner, batch=batch)))


def record() -> dict:
    return {f"{name}/{planner}": run(name, planner) for name in BUDGET for planner in (*PRESETS, "sequence")}


if __name__ == "__main__":
    RECORD.write_text(json.dumps(record(), indent=1) + "\n")
    sys.stdout.write(f"wrote {RECORD}\n")
