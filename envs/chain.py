"""Solve a G-TAMP spec subproblem by subproblem (seed §8) and chain the results into one plan.

Each subproblem of `envs.decompose` is searched from the world the previous ones left; its best plan's
operators are made concrete (which obstacle a "next obstacle" step moved) and its end state becomes the
next start. The chained plan is then replayed as one `GTAMP` problem over the concrete skeleton, so the
answer is checked end to end by the same operators, engine and roadmap. The seed's assumption — later
regions stay reachable whatever the earlier packing — is checked after each region: every object still to
be packed must have a motion to it with only walls and packed objects in the way.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import numpy as np

from envs.decompose import APPROACH, Unsolvable, decompose, subproblem
from envs.fetching import Fetching
from envs.gtamp import GTAMP
from envs.operators import Operator, World
from envs.spec import Spec
from gtamp_jax.voot import SearchResult

__all__ = ["Chained", "Solver", "solve"]

Search = Callable[[GTAMP, int, int], SearchResult]  # (problem, budget, seed) -> the search's result


@dataclasses.dataclass
class Chained:
    """A chained plan: `status` "solved" or "failed" (then `failure` says which subproblem and why)."""

    status: str
    skeleton: list[Operator]  # concrete operators of the plan, in order
    plan: list[np.ndarray]  # κ per operator
    operations: list[str]  # the operators in words
    best_return: float  # the chained plan's return as one GTAMP problem (placed − length)
    subproblems: list[dict]  # per subproblem: name, status, simulations, evaluations, operations, wall/compile s
    assumptions: list[dict]  # after each region: objects still reachable with only packed objects in the way
    history: np.ndarray  # task objects packed after each simulation spent, over the subproblems in order
    failure: str | None
    wall_s: float  # search seconds, compiles excluded
    compile_s: float
    total_s: float  # end to end: decomposition, searches, compiles and the final replay

    @property
    def num_operations(self) -> int:
        return len(self.plan)


def _unbatched(world: World) -> World:
    return World(*(np.asarray(a)[0] for a in world))


def _concrete(problem: GTAMP, plan: list[np.ndarray], keep: int) -> tuple[list[Operator], list[np.ndarray], World]:
    """The first `keep` steps of `plan` with their objects resolved, and the state after them."""
    steps = problem.replay(plan[:keep])
    state = jax.tree.map(lambda a: np.asarray(a)[None], problem.init_state())
    ops, kappa = [], []
    for t, step in enumerate(steps):
        op = problem.skeleton[t]
        obj = int(problem.resolve(op, World(*state))[0])
        ops.append(Operator(op.kind, (obj,), op.region))
        kappa.append(np.asarray(plan[t])[: op.dim])
        state = step.state
    return ops, kappa, _unbatched(World(*state))


def _reachable(base: GTAMP, world: World, objects: list[str]) -> dict[str, bool]:
    """Whether a motion reaches a pick pose of each of `objects` with only walls and packed objects in its way."""
    out = {}
    for name in objects:
        try:
            Fetching(
                base.spec,
                target=name,
                region=next(iter(base.spec.regions)),
                fetch=False,
                approach=APPROACH,
                movable=[i for i in range(len(base.spec.objects)) if not world.placed[i]],
                init=world,
                share=base,
            )
            out[name] = True
        except ValueError:
            out[name] = False
    return out


def solve(
    spec: Spec,
    search: Search,
    budget: int,
    seed: int = 0,
    park: str | None = None,
    lookahead: bool = True,
    retries: int = 2,
    engine: str = "mujoco",
    **options,
) -> Chained:
    """Solve every subproblem of `spec` with `search(problem, budget, seed)` (`budget` simulations each,
    and up to `retries` fresh searches with other seeds when one ends without its goal); each subproblem
    keeps its best plan that reaches the goal.

    `park`: the region cleared obstacles go to (default: the first region that is no task's key region, else
    the first region). `lookahead=False` places greedily, without the room test. `options`: `GTAMP`
    keyword arguments shared by every subproblem (rewards, settle, estimate_motion, engine options).
    """
    keys = {g.region for g in spec.task}
    park = park or next((r for r in spec.regions if r not in keys), next(iter(spec.regions)))
    if park not in spec.regions:
        raise ValueError(f"park: unknown region {park!r}; regions are {sorted(spec.regions)}")
    engine_options = {
        k: options.pop(k) for k in list(options) if k not in ("rewards", "settle", "settle_tol", "estimate_motion")
    }
    base = GTAMP(spec, engine=engine, **options, **engine_options)
    world = _unbatched(jax.tree.map(lambda a: np.asarray(a)[None], base.init_state()))
    skeleton, plan, rows, assumptions, history = [], [], [], [], []
    done: set[str] = set()
    failure, wall, compile_s, started = None, 0.0, 0.0, time.perf_counter()
    subs = decompose(spec)
    for i, sub in enumerate(subs):
        t0 = time.perf_counter()
        row = {"name": sub.name, "simulations": 0, "evaluations": 0, "operations": 0, "wall_s": 0.0, "compile_s": 0.0}
        try:
            problem = subproblem(sub, world, base, park, done, lookahead=lookahead, seed=seed + i, **options)
        except Unsolvable as err:
            failure = str(err)
            rows.append(row | {"status": "failed", "why": failure})
            break
        if problem is None:
            rows.append(row | {"status": "skipped: nothing in the way", "wall_s": time.perf_counter() - t0})
            continue
        for attempt in range(retries + 1):
            res = search(problem, budget, seed + i + 1000 * attempt)
            wall, compile_s = wall + res.wall_s, compile_s + res.compile_s
            row["simulations"] += res.num_simulations
            row["evaluations"] += res.num_evaluations
            row["wall_s"] += res.wall_s
            row["compile_s"] += res.compile_s
            history.append(np.full(res.num_simulations, float(len(done))))
            if res.status == "goal":
                break
        row |= {"searches": attempt + 1, "status": res.status}
        if res.status != "goal":
            failure = f"{sub.name}: {_why(problem, res)}" + (f" (in each of {retries + 1} searches)" if retries else "")
            rows.append(row | {"why": failure})
            break
        goal_plan, row["return"] = _best_goal_plan(problem, res)
        keep = 2 if sub.kind == "pack" else len(goal_plan)
        ops, kappa, world = _concrete(problem, goal_plan, keep)
        skeleton += ops
        plan += kappa
        row["operations"] = len(ops)
        rows.append(row)
        if sub.kind == "pack":
            done.add(sub.obj)
            history[-1][-1] = len(done)
            goal = next(g for g in spec.task if sub.obj in g.objects)
            if set(goal.objects) <= done:
                later = [o for g in spec.task for o in g.objects if o not in done]
                reach = _reachable(base, world, later)
                assumptions.append(
                    {
                        "after": goal.region,
                        "holds": all(reach.values()),
                        "unreachable": [o for o, ok in reach.items() if not ok],
                    }
                )
    status, best = "failed", -np.inf
    operations = []
    if skeleton:
        whole = GTAMP(spec, skeleton=skeleton, share=base, **options)
        steps = whole.replay(plan)
        operations = whole.describe()
        ok = len(steps) == len(plan) and all(bool(s.feasible[0]) for s in steps)
        best = float(sum(s.reward[0] for s in steps))
        if failure is None:
            if ok and bool(whole.is_goal(steps[-1].state)[0]):
                status = "solved"
            else:
                failure = "the chained plan does not replay to the goal as one problem"
    elif failure is None:
        failure = "the task needs no operation"
    return Chained(
        status,
        skeleton,
        plan,
        operations,
        best,
        rows,
        assumptions,
        np.concatenate(history) if history else np.zeros(0),
        failure,
        wall,
        compile_s,
        time.perf_counter() - started,
    )


def _best_goal_plan(problem: GTAMP, res) -> tuple[list[np.ndarray], float]:
    """κ per depth of the best-return path of `res.tree` that ends in a goal, and its return."""
    t = res.tree
    best, plan = -np.inf, []
    for edge in np.flatnonzero(t.edge_goal[: t.num_edges]):
        path = t.path_to(int(t.edge_node[edge])) + [int(edge)]
        g = 0.0
        for e in reversed(path):
            g = float(t.edge_reward[e]) + problem.discount * g
        if g > best:
            best, plan = g, [t.edge_kappa[e].copy() for e in path]
    return plan, best


def _why(problem: GTAMP, res) -> str:
    """Why a subproblem's search ended without its goal: the deepest step it made feasible."""
    t = res.tree
    depth = int(t.node_depth[: t.num_nodes].max())
    words = problem.describe()
    if depth == 0:
        return f"every κ of its first step, {words[0]}, was infeasible ({res.num_evaluations} tried)"
    step = words[min(depth, len(words) - 1)]
    why = (
        f"no goal in {res.num_simulations} simulations; the deepest feasible prefix has {depth} of "
        f"{problem.horizon} steps, and {step} failed after it"
    )
    if no_room := getattr(problem, "num_no_room", 0):
        names = ", ".join(problem.spec.objects[o].name for o in getattr(problem, "ahead", ()))
        why += f" ({no_room} placements fit but left no room for {names})"
    return why


class Solver:
    """`solve` with its spec and options bound: `Solver(spec, **options).solve(search, budget, seed)`."""

    def __init__(self, spec: Spec, **options):
        self.spec, self.options = spec, options

    def solve(self, search: Search, budget: int, seed: int = 0) -> Chained:
        return solve(self.spec, search, budget, seed, **self.options)

    def plan_problem(self, skeleton: list[Operator]) -> GTAMP:
        """The chained plan's skeleton as one problem (to replay or render it)."""
        options = {k: v for k, v in self.options.items() if k not in ("park", "lookahead", "retries")}
        return GTAMP(self.spec, skeleton=skeleton, **options)
