"""`legged-fault`: the command line. Each subcommand parses here and runs in its own module."""

from __future__ import annotations

import argparse
import sys

from legged_fault.config import ConfigError


def _bench_sim(args: argparse.Namespace) -> None:
    from legged_fault.benchmarks import bench_sim

    bench_sim(num_envs=args.num_envs, threads=args.threads, terrain=args.terrain, trials=args.trials,
              steps=args.steps, as_json=args.json, overrides=args.set)


def _bench_env(args: argparse.Namespace) -> None:
    from legged_fault.benchmarks import bench_env

    bench_env(num_envs=args.num_envs, threads=args.threads, terrain=args.terrain, trials=args.trials,
              steps=args.steps, as_json=args.json, overrides=args.set)


def _terrain(args: argparse.Namespace) -> None:
    from legged_fault.envs.terrain import export_terrain

    export_terrain(args.preset, args.seed, args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="legged-fault", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    bench = sub.add_parser("bench", help="throughput benchmarks").add_subparsers(dest="what", required=True)
    for name, func, what, cfg in (("sim", _bench_sim, "the batched simulator", "SimCfg"),
                                  ("env", _bench_env, "the full task step", "TaskCfg")):
        b = bench.add_parser(name, help=f"{what} vs raw MuJoCo, side by side")
        b.add_argument("--num-envs", type=int, default=1024)
        b.add_argument("--threads", type=int, default=0, help="0: every core")
        b.add_argument("--terrain", default="curriculum", help="terrain preset")
        b.add_argument("--trials", type=int, default=5, help="alternating trials of each (>= 5 for a median)")
        b.add_argument("--steps", type=int, default=25, help="policy steps per trial")
        b.add_argument("--json", action="store_true", help="print one JSON object")
        b.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=f"override a {cfg} field")
        b.set_defaults(func=func)

    ter = sub.add_parser("terrain", help="write a terrain as a mesh (.obj/.ply) or heights (.npz)")
    ter.add_argument("--preset", required=True)
    ter.add_argument("--seed", type=int, default=0)
    ter.add_argument("--out", required=True)
    ter.set_defaults(func=_terrain)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except ConfigError as exc:
        print(f"legged-fault: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
