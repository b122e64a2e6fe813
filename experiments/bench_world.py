"""World benchmark: collision checks per second for pick, place and motion-edge configurations on both
engines, against raw native `mj_collision` on 1 and 2 threads, and what each MJX measure buys.

    python -m experiments.bench_world [--problem configs/problems/two_regions_blocked.toml] [--seconds 1]

Configurations come from the problem's operators: pick end poses (random κ at the start state), place
end poses carrying an object (random κ after a feasible pick) and the poses along random roadmap edges
carrying it. Each rate is steady state over about `--seconds` of calls after a first call, whose time is
reported apart as compile seconds. The raw limit is a plain loop of `mj_kinematics` + `mj_collision`
over the same pick configurations on 1 and 2 Python threads (MuJoCo releases the GIL). The MJX
measures: filtered pairs against all pairs (and the contact slots each allocates), power-of-two batch
buckets against exact sizes for a run of varied batch sizes, and the persistent compilation cache
(first call in a fresh process, cold and warm). Also whole operator evaluations per second (geometry,
verdict and motion) through `GTAMP.step_batch`. Writes `OUT/world.json` and the `world` section of
`benchmarks/RESULTS.md`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import mujoco
import numpy as np

from envs import checks, gtamp, operators, spec
from envs.checks import Configs
from experiments.bench_blackbox import write_section

BATCHES = (1, 64, 1024)


def _rows(c: Configs, idx: np.ndarray) -> Configs:
    return Configs(*(a[idx] for a in c))


def workloads(problem: gtamp.GTAMP, n: int, seed: int = 0) -> dict[str, Configs]:
    """`n` configurations of each kind from the problem's own operators."""
    rng = np.random.default_rng(seed)
    sp = problem.spec
    s0 = operators.World(*(np.repeat(np.asarray(a)[None], n, 0) for a in problem.init_state()))
    objects = rng.choice(problem.task_objects, n)
    lo, hi = operators.PICK_BOX
    picks = operators.pick(sp, s0, objects, rng.uniform(lo, hi, (n, 6)))
    # a feasible pick of the first task object to carry it for the place and motion workloads
    first = problem.task_objects[0]
    trial = rng.uniform(lo, hi, (256, 6))
    one = operators.World(*(a[:256] for a in s0))
    out = problem.step_batch(
        one,
        np.zeros(256, int) + _depth_of_pick(problem, first),
        np.pad(trial, ((0, 0), (0, problem.kappa_dim - 6))).astype(np.float32),
    )
    k = int(np.flatnonzero(out.feasible)[0])
    held = operators.World(*(np.repeat(a[k : k + 1], n, 0) for a in out.state))
    region = problem.key[int(first)]
    plo, phi = operators.place_box(sp, region)
    places = operators.place(sp, held, np.full(n, first), region, np.ones(n, bool), rng.uniform(plo, phi, (n, 3)))
    rm = problem.roadmap
    edges = rng.integers(0, rm.num_edges, max(1, n // rm.points))
    poses = rm.edge_poses[edges].reshape(-1, 3)[:n]
    m = len(poses)
    carrying = Configs(
        np.concatenate([poses, np.repeat(held.arm[:1], m, 0)], -1),
        np.repeat(held.objects[:1], m, 0),
        np.repeat(held.held[:1], m),
        np.repeat(held.carry[:1], m, 0),
        np.full(m, -1),
    )
    return {"pick": picks.config, "place": places.config, "motion edge": carrying}


def _depth_of_pick(problem: gtamp.GTAMP, obj: int) -> int:
    return next(t for t, op in enumerate(problem.skeleton) if op.kind == "pick" and op.objects[0] == obj)


def rate(fn, c: Configs, batch: int, seconds: float) -> tuple[float, float]:
    """(first-call seconds, steady checks per second) of `fn` on batches of `batch` rows of `c`."""
    n = c.robot.shape[0]
    t0 = time.perf_counter()
    fn(_rows(c, np.arange(batch) % n))
    first = time.perf_counter() - t0
    done, start, i = 0, time.perf_counter(), 0
    while time.perf_counter() - start < seconds or done < 2 * batch:
        fn(_rows(c, (np.arange(batch) + i * batch) % n))
        done += batch
        i += 1
    return first, done / (time.perf_counter() - start)


def raw_native(scene, c: Configs, threads: int, seconds: float) -> float:
    """Checks per second of plain `mj_kinematics` + `mj_collision` over `c`'s qpos rows on `threads` threads."""
    qpos = checks._Layout(scene).qpos(c)
    datas = [mujoco.MjData(scene.model) for _ in range(threads)]

    def work(k: int) -> int:
        d, count, start = datas[k], 0, time.perf_counter()
        rows = qpos[k::threads]
        while time.perf_counter() - start < seconds:
            for q in rows:
                d.qpos[:] = q
                mujoco.mj_kinematics(scene.model, d)
                mujoco.mj_collision(scene.model, d)
            count += len(rows)
        return count

    start = time.perf_counter()
    with ThreadPoolExecutor(threads) as ex:
        total = sum(ex.map(work, range(threads)))
    return total / (time.perf_counter() - start)


def all_pairs(scene):
    """The same scene with every geom colliding with every other (the unfiltered model)."""
    import copy

    wide = copy.copy(scene)
    s = mujoco.MjSpec.from_string(scene.xml)
    for g in s.geoms:
        g.contype = g.conaffinity = 1
    model = s.compile()
    wide.model, wide.xml = model, s.to_xml()
    return wide


def contact_slots(scene) -> int:
    from mujoco import mjx

    return int(mjx.make_data(mjx.put_model(scene.model))._impl.contact.dist.shape[0])


_COLD = """
import time, sys
from envs import spec, scene, checks
sc = scene.build(spec.load(sys.argv[1]))
c = checks.MJXChecker(sc, cache_dir=sys.argv[2])
zeros = __import__('numpy').zeros
t = time.perf_counter(); c(checks.configs(zeros((64, 6)), zeros((64, sc.num_objects, 3))))
print(time.perf_counter() - t)
"""


def cache_effect(problem_path: str) -> tuple[float, float]:
    """First-call seconds of an MJX checker in a fresh process: empty cache, then the same cache warm."""
    with tempfile.TemporaryDirectory() as cache:
        out = []
        for _ in range(2):
            res = subprocess.run(
                [sys.executable, "-c", _COLD, problem_path, cache], capture_output=True, text=True, check=True
            )
            out.append(float(res.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


_BUCKETS = """
import json, sys, time
import numpy as np
from envs import checks, gtamp, spec
from experiments import bench_world as bw
problem = gtamp.GTAMP(spec.load(sys.argv[1]))
c = bw.workloads(problem, 1024)["pick"]
ch = checks.MJXChecker(problem.scene, min_batch=1, cache_dir=None)
call = ch if sys.argv[2] == "bucketed" else lambda rows: ch._fn(*(a.astype(np.float32) for a in
    (ch.layout.qpos(rows), *ch.layout.carry(rows))))[0].block_until_ready()
t0 = time.perf_counter()
for s in json.loads(sys.argv[3]):
    call(bw._rows(c, np.arange(s)))
print(time.perf_counter() - t0)
"""


def bucket_effect(problem_path: str, sizes: list[int]) -> tuple[float, float, int, int]:
    """Seconds for calls of varied `sizes`, power-of-two buckets against exact sizes, each in a fresh
    process without the persistent cache."""
    times = []
    for how in ("bucketed", "exact"):
        res = subprocess.run(
            [sys.executable, "-c", _BUCKETS, problem_path, how, json.dumps(sizes)],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "GTAMP_JAX_CACHE": ""},
        )
        times.append(float(res.stdout.strip().splitlines()[-1]))
    shapes = len({1 << (s - 1).bit_length() for s in sizes}), len(set(sizes))
    return times[0], times[1], shapes[0], shapes[1]


def operator_rate(
    problem: gtamp.GTAMP, depth: int, state: operators.World, n: int, seconds: float, rng, warm: int = 5
) -> tuple[float, float]:
    """(first-call seconds, operator evaluations per second) of `step_batch` at `depth` on batches of `n`."""
    box = problem.space(depth)
    states = operators.World(*(np.repeat(a[:1], n, 0) for a in state))

    def call():
        k = np.zeros((n, problem.kappa_dim), np.float32)
        k[:, : box.dim] = rng.uniform(box.lo, box.hi, (n, box.dim))
        problem.step_batch(states, np.full(n, depth), k)

    t0 = time.perf_counter()
    call()
    first = time.perf_counter() - t0
    for _ in range(warm):  # the motion search meets new batch shapes during its first calls
        call()
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or done < 2 * n:
        call()
        done += n
    return first, done / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default="configs/problems/two_regions_blocked.toml")
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--out", default="benchmarks/world")
    parser.add_argument("--results", default="benchmarks/RESULTS.md")
    args = parser.parse_args(argv)
    sp = spec.load(args.problem)
    rng = np.random.default_rng(0)
    report: dict = {
        "problem": args.problem,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "versions": {"jax": jax.__version__, "mujoco": mujoco.__version__},
    }
    native = gtamp.GTAMP(sp, engine="mujoco")
    t0 = time.perf_counter()
    mjx = gtamp.GTAMP(sp, engine="mjx", scene=native.scene, min_batch=1)
    report["roadmap"] = {
        "nodes": native.roadmap.num_nodes,
        "edges": native.roadmap.num_edges,
        "static checks": native.roadmap.static_checks,
        "mjx build s": time.perf_counter() - t0,
    }
    scene = native.scene
    report["geoms"] = int(scene.model.ngeom)
    work = workloads(native, 4096)
    engines = {"mujoco": native.check, "mjx": mjx.check}
    report["checks"] = []
    for kind, c in work.items():
        for name, ch in engines.items():
            for b in BATCHES:
                first, r = rate(ch, c, b, args.seconds)
                per_edge = native.roadmap.points if kind == "motion edge" else 1
                report["checks"].append(
                    {"kind": kind, "engine": name, "batch": b, "first_s": first, "rate": r, "per": per_edge}
                )
                print(f"{kind:12s} {name:7s} B={b:5d} first {first:7.2f} s  {r:10.0f} checks/s", flush=True)
    report["raw"] = {t: raw_native(scene, work["pick"], t, args.seconds) for t in (1, 2)}
    print("raw", report["raw"], flush=True)
    wide = all_pairs(scene)
    wide_check = checks.MJXChecker(wide, min_batch=1, broadphase=0)
    first, r = rate(wide_check, work["pick"], 1024, args.seconds)
    report["mjx all pairs"] = {
        "first_s": first,
        "rate": r,
        "slots": contact_slots(wide),
        "filtered slots": contact_slots(scene),
    }
    report["native all pairs"] = rate(checks.NativeChecker(wide), work["pick"], 1024, args.seconds)[1]
    print("all pairs", report["mjx all pairs"], report["native all pairs"], flush=True)
    report["broadphase"] = {}
    for k in (0, 4, 7):
        ch = checks.MJXChecker(scene, min_batch=1, broadphase=k)
        first, r = rate(ch, work["pick"], 1024, args.seconds)
        report["broadphase"][k] = {"rate": r, "fallbacks": ch.num_fallbacks}
    print("broadphase", report["broadphase"], flush=True)
    sizes = [int(s) for s in rng.integers(20, 1000, 8)]  # what a search meets: varied batch sizes
    report["buckets"] = dict(
        zip(
            ("bucketed_s", "exact_s", "bucketed_shapes", "exact_shapes"),
            bucket_effect(args.problem, sizes),
            strict=True,
        )
    )
    print("buckets", report["buckets"], flush=True)
    report["cache"] = dict(zip(("cold_s", "warm_s"), cache_effect(args.problem), strict=True))
    print("cache", report["cache"], flush=True)
    s0 = operators.World(*(np.asarray(a)[None] for a in native.init_state()))
    pick_depth = _depth_of_pick(native, int(native.task_objects[0]))
    report["operators"] = []
    for name, problem in (("mujoco", native), ("mjx", gtamp.GTAMP(sp, engine="mjx", scene=scene))):
        first, r = operator_rate(problem, pick_depth, s0, 64, args.seconds, rng)
        report["operators"].append({"engine": name, "operator": "pick", "batch": 64, "first_s": first, "rate": r})
        print("operators", name, first, r, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".world.json.tmp"
    tmp.write_text(json.dumps(report, indent=1))
    tmp.replace(out / "world.json")
    command = "python -m experiments.bench_world" + (" " + " ".join(argv) if argv else "")
    write_section(Path(args.results), "world", summarise(report, command))
    print(summarise(report, command))
    return 0


def summarise(r: dict, command: str) -> str:
    raw2 = r["raw"][2]
    lines = [
        f"Command: `{command}`. Machine: {r['machine']}, jax {r['versions']['jax']}, mujoco {r['versions']['mujoco']}. "
        f"Scene: `{r['problem']}`, {r['geoms']} geoms; roadmap {r['roadmap']['nodes']} nodes, {r['roadmap']['edges']} "
        "edges "
        f"({r['roadmap']['static checks']} static checks to build). Steady-state checks per second after a first call, "
        "whose seconds (compile, for MJX, with JAX's persistent cache warm from earlier runs; cold and warm are "
        "compared below) are in brackets. A motion edge is "
        f"{r['checks'][-1]['per']} poses; its rate counts poses.",
        "",
        "| configurations | engine | batch 1 | batch 64 | batch 1024 | × raw 2-thread limit (B=1024) |",
        "|---|---|---|---|---|---|",
    ]
    by = {(c["kind"], c["engine"], c["batch"]): c for c in r["checks"]}
    for kind in dict.fromkeys(c["kind"] for c in r["checks"]):
        for engine in ("mujoco", "mjx"):
            cells = [f"{by[(kind, engine, b)]['rate']:,.0f} ({by[(kind, engine, b)]['first_s']:.2f})" for b in BATCHES]
            lines.append(
                f"| {kind} | {engine} | " + " | ".join(cells) + f" | {by[(kind, engine, 1024)]['rate'] / raw2:.2f} |"
            )
    nat = {k: by[(k, "mujoco", 1024)]["rate"] for k in dict.fromkeys(c["kind"] for c in r["checks"])}
    mjx = {k: by[(k, "mjx", 1024)]["rate"] for k in nat}
    slow = ", ".join(f"{k} {nat[k] / mjx[k]:.0f}×" for k in nat)
    a, bk, ca, bp = r["mjx all pairs"], r["buckets"], r["cache"], r["broadphase"]
    lines += [
        "",
        f"Raw native `mj_kinematics` + `mj_collision` (contacts on, Python loop): {r['raw'][1]:,.0f} checks/s on 1 "
        "thread, "
        f"{raw2:,.0f} on 2. Native at batch 1024 is {nat['pick'] / raw2:.2f}× the 2-thread limit on picks. MJX is "
        "slower than "
        f"native at batch 1024 by: {slow}.",
        "",
        "What the MJX measures buy (pick configurations, batch 1024 unless said; each row changes one "
        "thing from the default, which has all of them; the workspace's sides are planes throughout):",
        "",
        "| measure | without | with |",
        "|---|---|---|",
        f"| robot-only pairs (contype/conaffinity), no cull | all pairs: {a['rate']:,.0f} checks/s, {a['slots']} "
        "contact slots | "
        f"{bp[0]['rate']:,.0f} checks/s, {a['filtered slots']} contact slots |",
        f"| MJX's bounding-sphere cull, k nearest box pairs, exact by fallback | off: {bp[0]['rate']:,.0f} checks/s | "
        f"k = 7 (default): {bp[7]['rate']:,.0f} checks/s ({bp[7]['fallbacks']} fallbacks); k = 4: {bp[4]['rate']:,.0f} "
        f"({bp[4]['fallbacks']} fallbacks, each a call of the uncut kernel) |",
        f"| power-of-two batch buckets (8 calls of sizes 20–1000) | exact sizes: {bk['exact_s']:.1f} s, "
        f"{bk['exact_shapes']} compiles | "
        f"{bk['bucketed_s']:.1f} s, {bk['bucketed_shapes']} compiles |",
        f"| persistent compilation cache (first call, fresh process, batch 64) | cold: {ca['cold_s']:.1f} s | warm: "
        f"{ca['warm_s']:.1f} s |",
        "",
        f"Native with all pairs: {r['native all pairs']:,.0f} checks/s (its distance sensors are per robot-geom pair "
        "either way).",
        "",
        "Whole operator evaluations (geometry, verdict, roadmap motion; default checker settings), batch 64 of "
        "random pick κ at the start state, after 5 warm-up calls (the first call's seconds apart):",
        "",
        "| engine | evaluations/s | first call s |",
        "|---|---|---|",
    ]
    lines += [f"| {o['engine']} | {o['rate']:,.0f} | {o['first_s']:.2f} |" for o in r["operators"]]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
