"""`gtamp render RESULT`: draw a G-TAMP plan from a planning results file (`runs.jsonl`).

The row's problem is rebuilt from its config and its best plan replayed: a top-down PNG shows the
workspace, walls, regions (connecting regions hatched), objects before (faded) and after, the robot's
paths, and — when the run saved its tree next to the results (`save_trees = true`) — the positions of
infeasible place samples, faded. Where MuJoCo can open a GL context (EGL or OSMesa, `MUJOCO_GL`), a
frame of the final state is written beside it; without one the command says so.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from experiments import plots
from experiments.config import ConfigError, from_dict

__all__ = ["main_render", "top_down"]


def _rect(ax, center, yaw, size, **style) -> None:
    from envs.spec import corners

    q = corners(np.asarray(center, float), np.asarray(yaw, float), np.asarray(size, float) / 2)
    ax.fill(q[:, 0], q[:, 1], **style)


def top_down(problem, steps, path: Path, infeasible: np.ndarray | None = None, title: str = "") -> None:
    """The plan's top-down view as a PNG."""
    sp = problem.spec
    fig, ax = plots.plt.subplots(
        figsize=(8, 8 * (sp.workspace.hi[1] - sp.workspace.lo[1]) / (sp.workspace.hi[0] - sp.workspace.lo[0]) + 0.6),
        dpi=110,
    )
    (x0, y0), (x1, y1) = sp.workspace.lo, sp.workspace.hi
    ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.3")
    for name, r in sp.regions.items():
        ax.add_patch(
            plots.matplotlib.patches.Rectangle(
                r.lo, r.hi[0] - r.lo[0], r.hi[1] - r.lo[1], fill=False, ls="--", color="tab:green"
            )
        )
        ax.text(r.lo[0] + 0.05, r.hi[1] - 0.15, name, color="tab:green", fontsize=8)
    for c in sp.connecting:
        r = c.region
        ax.add_patch(
            plots.matplotlib.patches.Rectangle(
                r.lo, r.hi[0] - r.lo[0], r.hi[1] - r.lo[1], fill=False, hatch="//", color="tab:olive"
            )
        )
    for w in sp.walls:
        _rect(ax, w.center, w.yaw, w.size[:2], color="0.35")
    start = problem.init_state()
    end = steps[-1].state if steps else None

    def inside(p):
        return x0 - 1 <= p[0] <= x1 + 1 and y0 - 1 <= p[1] <= y1 + 1

    for i, o in enumerate(sp.objects):
        before = np.asarray(start.objects[i])
        if inside(before):
            _rect(ax, before[:2], before[2], o.size[:2], color="tab:orange", alpha=0.25)
        if end is not None:
            after = np.asarray(end.objects[0, i])
            if inside(after):
                _rect(ax, after[:2], after[2], o.size[:2], color="tab:orange", alpha=0.9)
                ax.text(after[0], after[1], o.name, fontsize=6, ha="center", va="center")
    if getattr(problem, "volume", None) is not None:
        for q in problem.volume[::3]:
            ax.fill(q[:, 0], q[:, 1], color="tab:purple", alpha=0.04, lw=0)
    if infeasible is not None and len(infeasible):
        ax.scatter(
            infeasible[:, 0], infeasible[:, 1], marker="x", s=8, color="tab:red", alpha=0.2, label="infeasible samples"
        )
    for k, p in enumerate(problem.trace or []):
        ax.plot(p[:, 0], p[:, 1], color=plots.plt.cm.viridis(k / max(1, len(problem.trace) - 1)), lw=1.2)
    r = np.asarray(start.robot)
    _rect(ax, r[:2], r[2], sp.robot.footprint, color="tab:blue", alpha=0.5)
    if end is not None:
        r = np.asarray(end.robot[0])
        _rect(ax, r[:2], r[2], sp.robot.footprint, color="tab:blue", alpha=0.9)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    if infeasible is not None and len(infeasible):
        ax.legend(loc="upper right", fontsize=7)
    plots.save(fig, path)


def _frame(problem, end, path: Path) -> str:
    """A MuJoCo frame of the final state, or why there is none."""
    import mujoco

    from envs import checks

    try:
        renderer = mujoco.Renderer(problem.scene.model, 480, 640)
    except Exception as err:  # no GL context on this machine
        return (
            f"no MuJoCo frame: no GL backend here ({type(err).__name__}: {err}); "
            "set MUJOCO_GL=egl or osmesa where one exists"
        )
    data = mujoco.MjData(problem.scene.model)
    world = [np.asarray(a) for a in end]
    c = checks.Configs(np.concatenate([world[0], world[1]], -1), world[2], world[3], world[4], np.full(1, -1))
    data.qpos[:] = checks._Layout(problem.scene).qpos(c)[0]
    mujoco.mj_forward(problem.scene.model, data)
    renderer.update_scene(data)
    plots.plt.imsave(path, renderer.render())
    return f"frame: {path}"


def main_render(result: str, row: int = 0, out: str | None = None) -> int:
    from experiments import planning

    path = Path(result)
    if not path.is_file():
        raise ConfigError(f"render: no such results file {result!r}")
    try:
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        r = rows[row]
        cfg = from_dict(planning.PlanningConfig, r["config"])
    except (json.JSONDecodeError, IndexError, KeyError, TypeError) as err:
        raise ConfigError(f"render: {result} row {row} is not a planning results row ({type(err).__name__})") from None
    if cfg.problem.domain == "synthetic":
        raise ConfigError("render: the row's problem is synthetic; only G-TAMP problems have a scene to draw")
    problem = cfg.problem_of(r["seed"]).make()
    if cfg.problem.domain == "spec":
        from envs.operators import Operator

        if not r.get("skeleton"):
            raise ConfigError(f"render: {result} row {row} holds no operation to draw ({r.get('failure')})")
        problem = problem.plan_problem([Operator(k, tuple(o), g) for k, o, g in r["skeleton"]])
    problem.trace = []
    steps = problem.replay([np.asarray(k) for k in r["best_plan"]])
    infeasible = None
    tree = path.parent / "trees" / f"{r['method']}-seed{r['seed']}.npz"
    if tree.exists():
        data = np.load(tree)
        kinds = np.array([op.kind for op in problem.skeleton])
        depth = data["node_depth"][data["edge_node"]]
        bad = ~data["edge_feasible"] & (kinds[np.minimum(depth, len(kinds) - 1)] != "pick")
        infeasible = data["edge_kappa"][bad][:, :2]
    target = Path(out) if out else path.parent / f"plan-{r['method']}-seed{r['seed']}.png"
    title = f"{cfg.problem.title}: {r['method']} seed {r['seed']}, return {r['best_return']:.3g}, {len(steps)} steps"
    top_down(problem, steps, target, infeasible, title)
    print(f"top-down: {target} ({len(steps)} of {len(r['best_plan'])} steps replayed)")
    if steps:
        print(_frame(problem, steps[-1].state, target.with_name(target.stem + "-mujoco.png")))
    return 0
