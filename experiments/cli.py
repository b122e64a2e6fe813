"""`gtamp`: run experiment configs and benchmarks from the shell.

gtamp run CONFIG.toml [key=value ...]   one experiment; prints a summary table
gtamp train CONFIG.toml [key=value ...] trees → dataset → learned sampler and Q checkpoints
gtamp sweep CONFIG.toml [--ray [ADDR]]  its [sweep] table: settings × methods × seeds, resumable
gtamp report RESULTS_DIR                tables and plots of any results folder
gtamp render RESULTS.jsonl [--row N]    a G-TAMP plan drawn top-down (and a MuJoCo frame)
gtamp bench blackbox [--seeds N]        the black-box benchmark; writes benchmarks/
gtamp bench bbob [--dims D ...]         COCO's BBOB suite, VOO against pycma; writes benchmarks/bbob/
gtamp generate --seed N --objects M --out FILE   a solvable G-TAMP spec from a seed (envs.generate)
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from experiments.config import ConfigError, apply_overrides, from_dict, read


def load(command: str, config: str, overrides: list[str]) -> tuple[Any, dict, Callable[..., Any]]:
    """The validated config of `gtamp run` or `gtamp train`, its raw table and the function that runs it."""
    from experiments import blackbox, learning, planning

    raw = apply_overrides(read(config), overrides)
    if command == "train":
        if raw.get("kind") != "train":
            raise ConfigError(f'kind: a train config has kind = "train", got {raw.get("kind")!r}')
        return from_dict(learning.TrainRunConfig, raw), raw, learning.run
    kinds = {"blackbox": (blackbox.BlackboxConfig, blackbox.run), "planning": (planning.PlanningConfig, planning.run)}
    kind = raw.get("kind")
    if kind not in kinds:
        raise ConfigError(f"kind: must be one of {', '.join(repr(k) for k in kinds)}, got {kind!r}")
    schema, runner = kinds[kind]
    return from_dict(schema, raw), raw, runner


def _run(args: argparse.Namespace) -> int:
    from gtamp_jax import compiles

    cfg, raw, runner = load(args.command, args.config, args.overrides)
    compiles.use_persistent_cache(cfg.compile_cache)
    runner(cfg, raw, show_progress=not args.quiet)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from experiments import sweep

    return sweep.main_sweep(args.config, ray_address=args.ray, quiet=args.quiet, overrides=args.overrides)


def _report(args: argparse.Namespace) -> int:
    from experiments import report

    return report.main_report(args.results)


def _render(args: argparse.Namespace) -> int:
    from experiments import render

    return render.main_render(args.result, row=args.row, out=args.out)


def _generate(args: argparse.Namespace) -> int:
    from envs import generate

    try:
        witness = generate.write(args.seed, args.objects, args.out)
    except ValueError as err:
        print(f"gtamp: {err}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: {args.objects} task objects, a plan of {witness.operations} operations exists")
    return 0


def _bench(args: argparse.Namespace) -> int:
    if args.which == "bbob":
        from experiments import bench_bbob

        return bench_bbob.main(["--out", args.out or "benchmarks/bbob", *args.passthrough])
    from experiments import bench_blackbox

    return bench_blackbox.main(["--seeds", str(args.seeds), "--out", args.out or "benchmarks/blackbox"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gtamp", description="Plan the continuous parameters of task plans.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run an experiment config")
    run.add_argument("config", help="TOML config, e.g. configs/blackbox/griewank10.toml")
    run.add_argument("overrides", nargs="*", help="dotted overrides, e.g. budget=100 objective.dim=3")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(fn=_run)
    tr = sub.add_parser("train", help="collect search trees and train the learned sampler and Q model")
    tr.add_argument("config", help='TOML config of kind "train", e.g. configs/learning/tracking.toml')
    tr.add_argument("overrides", nargs="*", help="dotted overrides, e.g. collect.budget=200")
    tr.add_argument("--quiet", action="store_true", help="no progress bars")
    tr.set_defaults(fn=_run)
    sw = sub.add_parser("sweep", help="run (or finish) a config's [sweep]")
    sw.add_argument("config", help="TOML config with a [sweep] table, e.g. configs/sweeps/voo_omega.toml")
    sw.add_argument("overrides", nargs="*", help="dotted overrides applied before the sweep")
    sw.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=False,
        metavar="ADDRESS",
        help="run as Ray tasks on the cluster at ADDRESS (a local Ray instance without one)",
    )
    sw.add_argument("--quiet", action="store_true", help="no line per finished run")
    sw.set_defaults(fn=_sweep)
    rep = sub.add_parser("report", help="aggregate a results folder into tables and plots")
    rep.add_argument("results", help="a results folder, e.g. results/voo_omega")
    rep.set_defaults(fn=_report)
    ren = sub.add_parser("render", help="draw a G-TAMP plan from a planning results file")
    ren.add_argument("result", help="a planning runs.jsonl, e.g. results/two_rooms/runs.jsonl")
    ren.add_argument("--row", type=int, default=0, help="which run of the file (0: the first)")
    ren.add_argument("--out", default=None, help="PNG path (default: beside the results)")
    ren.set_defaults(fn=_render)
    bench = sub.add_parser("bench", help="run a benchmark and write its results table")
    bench.add_argument("which", choices=["blackbox", "bbob"])
    bench.add_argument("--seeds", type=int, default=5, help="blackbox: seeds per method")
    bench.add_argument("--out", default=None, help="default benchmarks/blackbox or benchmarks/bbob")
    bench.set_defaults(fn=_bench, passthrough=[])
    gen = sub.add_parser("generate", help="write a solvable G-TAMP spec generated from a seed")
    gen.add_argument("--seed", type=int, required=True)
    gen.add_argument("--objects", type=int, required=True, help="task objects, 3 to 30")
    gen.add_argument("--out", required=True, help="the problem file (TOML) to write")
    gen.set_defaults(fn=_generate)
    args, extra = parser.parse_known_args(argv)
    if (
        extra
        and args.command in ("run", "sweep", "train")
        and all("=" in item and not item.startswith("-") for item in extra)
    ):
        args.overrides += extra
    elif extra and args.command == "bench" and args.which == "bbob":
        args.passthrough = extra  # bench_bbob's own options (--dims, --instances, --functions, --jobs, ...)
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return args.fn(args)
    except ConfigError as err:
        print(f"gtamp: config error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
