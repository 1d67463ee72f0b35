"""`legged-fault`: the command line. Each subcommand parses here and runs in its own module."""

from __future__ import annotations

import argparse
import sys

from legged_fault.config import ConfigError, check_device, split_pair


def _task_set(args: argparse.Namespace) -> list[str]:
    """The --set pairs of a TaskCfg, retired keys screened as train screens them."""
    from legged_fault.train import task_overrides

    return task_overrides(args.set)


def _eval_overrides(args: argparse.Namespace) -> list[str]:
    """An eval's --set pairs, with its --threads as sim.threads."""
    return _task_set(args) + ([] if args.threads is None else [f"sim.threads={args.threads}"])


def _bench_sim(args: argparse.Namespace) -> None:
    from legged_fault.benchmarks import bench_sim

    bench_sim(num_envs=args.num_envs, threads=args.threads, terrain=args.terrain, trials=args.trials,
              steps=args.steps, as_json=args.json, overrides=args.set)


def _bench_env(args: argparse.Namespace) -> None:
    from legged_fault.benchmarks import bench_env

    bench_env(num_envs=args.num_envs, threads=args.threads, terrain=args.terrain, trials=args.trials,
              steps=args.steps, as_json=args.json, overrides=_task_set(args))


def _bench_train(args: argparse.Namespace) -> None:
    from legged_fault.benchmarks import bench_train

    bench_train(num_envs=args.num_envs, variant=args.variant, iterations=args.iterations, terrain=args.terrain,
                experiment=args.experiment, device=args.device, threads=args.threads, as_json=args.json,
                overrides=args.set)


def _sweep(args: argparse.Namespace) -> None:
    from legged_fault.sweep import run_sweep

    run_sweep(args.experiment)


def _report(args: argparse.Namespace) -> None:
    from legged_fault.report import write_report

    write_report(args.sweep, args.out)


def _terrain(args: argparse.Namespace) -> None:
    from legged_fault.envs.terrain import export_terrain

    export_terrain(args.preset, args.seed, args.out)


def _rollout(args: argparse.Namespace) -> None:
    from legged_fault.rollout import rollout

    rollout(policy=args.policy, faults=args.fault, onset=args.fault_onset, command=args.command,
            seconds=args.seconds, num_envs=args.num_envs, terrain=args.terrain, seed=args.seed, out=args.out,
            overrides=_task_set(args))


def _train(args: argparse.Namespace) -> None:
    from legged_fault.train import DEFAULT_EXPERIMENT, load_experiment, resume_cfg, train

    flags = {"variant": args.variant, "task.sim.num_envs": args.num_envs, "task.terrain.preset": args.terrain,
             "seed": args.seed, "log_dir": args.log_dir, "device": args.device, "task.sim.threads": args.threads}
    overrides = {k: v for k, v in flags.items() if v is not None}
    overrides |= dict(map(split_pair, args.set))
    more = {} if args.max_iterations is None else {"max_iterations": args.max_iterations}
    cfg = load_experiment(args.experiment or DEFAULT_EXPERIMENT, overrides | more)
    if args.variant and not args.log_dir and not args.experiment:
        cfg.log_dir = f"runs/{cfg.variant}_cpu"
    if args.resume:  # the run's own settings; the experiment only names its folder
        cfg = resume_cfg(cfg.log_dir, overrides, args.max_iterations)
    check_device(cfg.device)  # before any work
    train(cfg, resume=args.resume)


def _bench_export(args: argparse.Namespace) -> None:
    from legged_fault.benchmarks import bench_export

    bench_export(args.folder, steps=args.steps, as_json=args.json)


def _eval_ate(args: argparse.Namespace) -> None:
    from legged_fault.evaluation.ate import evaluate_ate

    evaluate_ate(args.checkpoint, num_envs=args.num_envs, terrain=args.terrain, command=args.command,
                 seconds=args.seconds, scenarios=args.scenario, seed=args.seed, json_out=args.json,
                 markdown_out=args.markdown, overrides=_eval_overrides(args), true_inputs=args.true_inputs,
                 onset=args.fault_onset)


def _eval_transition(args: argparse.Namespace) -> None:
    from legged_fault.evaluation.transition import evaluate_transition

    evaluate_transition(args.checkpoint, args.out, json_out=args.json, fault=args.fault, onset=args.onset,
                        seconds=args.seconds, command=args.command, seed=args.seed, overrides=_eval_overrides(args))


def _plot_curves(args: argparse.Namespace) -> None:
    from legged_fault.evaluation.curves import plot_curves

    plot_curves(args.runs, args.out, by_variant=args.by_variant, tags=args.tag)


def _play(args: argparse.Namespace) -> None:
    from legged_fault.evaluation.play import play

    play(args.checkpoint, rerun_out=args.rerun, viewer=args.viewer, num_envs=args.num_envs, seconds=args.seconds,
         faults=args.fault, onset=args.fault_onset, command=args.command, terrain=args.terrain, seed=args.seed,
         overrides=_task_set(args))


def _export(args: argparse.Namespace) -> None:
    from legged_fault.export import export_policy

    export_policy(args.checkpoint, args.format, args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="legged-fault", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    bench = sub.add_parser("bench", help="throughput and latency benchmarks")
    bench = bench.add_subparsers(dest="what", required=True)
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
    bt = bench.add_parser("train", help="seconds per training iteration: simulation, task, policy inference, update, "
                                        "host-device copies; the collection against raw MuJoCo")
    bt.add_argument("--num-envs", type=int, default=1024)
    bt.add_argument("--variant", default="dreamflex")
    bt.add_argument("--iterations", type=int, default=3)
    bt.add_argument("--terrain", default="curriculum")
    bt.add_argument("--experiment", default="cpu", help="experiments/NAME.yaml or a path (default: cpu)")
    bt.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N: the policy, storage and task")
    bt.add_argument("--threads", type=int, default=0, help="simulator threads (0: every core)")
    bt.add_argument("--json", action="store_true", help="print one JSON object")
    bt.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a TrainCfg field")
    bt.set_defaults(func=_bench_train)
    be = bench.add_parser("export", help="per-step latency of an exported policy at batch 1 on one CPU thread")
    be.add_argument("folder", help="a folder written by legged-fault export (policy.json and policy.onnx / .pt)")
    be.add_argument("--steps", type=int, default=1000, help="timed steps per file")
    be.add_argument("--json", action="store_true", help="print one JSON object")
    be.set_defaults(func=_bench_export)

    tr = sub.add_parser("train", help="train a variant with PPO on rsl-rl (default: the CPU-sized DreamFLEX run)")
    tr.add_argument("--experiment", help="experiments/NAME.yaml or a path (default: cpu)")
    tr.add_argument("--variant", help="dreamflex, no_fault_vector, no_modulation, oracle, ftnet, kim")
    tr.add_argument("--num-envs", type=int)
    tr.add_argument("--max-iterations", type=int, help="iterations to train (K more, with --resume; per phase for kim)")
    tr.add_argument("--terrain", help="terrain preset")
    tr.add_argument("--seed", type=int)
    tr.add_argument("--log-dir", help="run folder: checkpoints, tensorboard events, config")
    tr.add_argument("--resume", action="store_true",
                    help="continue the run in --log-dir with its config.yaml (flags and --set change it) "
                         "from its last checkpoint to its planned iterations")
    tr.add_argument("--device", help="cpu, cuda or cuda:N: the policy, storage and task")
    tr.add_argument("--threads", type=int, help="simulator threads (default 0: every core)")
    tr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a TrainCfg field")
    tr.set_defaults(func=_train)

    sw = sub.add_parser("sweep", help="train variants x seeds of an experiment file, measure each as Table III, "
                                      "then a summary table")
    sw.add_argument("experiment", help="experiments/NAME.yaml with a `sweep:` section")
    sw.set_defaults(func=_sweep)

    rp = sub.add_parser("report", help="the results folder from a sweep's: Table III against the paper's, "
                                       "the figures, the checkpoints, a README generated from the JSON files")
    rp.add_argument("sweep", metavar="SWEEP_DIR", help="the `out` folder of a `legged-fault sweep`")
    rp.add_argument("--out", required=True, metavar="DIR", help="the results folder (created; its parent must exist)")
    rp.set_defaults(func=_report)

    ro = sub.add_parser("rollout", help="run a policy in a forced fault scenario, save per-step arrays (.npz)")
    ro.add_argument("--policy", required=True, help="zero, random (uniform in [-1, 1]) or a checkpoint path")
    ro.add_argument("--fault", action="append", default=[], metavar="SPEC",
                    help="JOINT:locked[:Q_CEN|:hold], JOINT:weakened[:K_TAU] or none (default); "
                         "repeat for several joints")
    ro.add_argument("--fault-onset", type=float, default=0.0, metavar="SECONDS",
                    help="when the faults set in (default 0)")
    ro.add_argument("--command", default="1.0,0,0", help="vx,vy,yaw in m/s, m/s, rad/s (default 1.0,0,0)")
    ro.add_argument("--seconds", type=float, default=10.0, help="simulated time (default 10)")
    ro.add_argument("--num-envs", type=int, default=1)
    ro.add_argument("--terrain", default="flat", help="terrain preset (default flat)")
    ro.add_argument("--seed", type=int, default=0)
    ro.add_argument("--out", required=True, help="FILE.npz")
    ro.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a TaskCfg field")
    ro.set_defaults(func=_rollout)

    ter = sub.add_parser("terrain", help="write a terrain as a mesh (.obj/.ply) or heights (.npz)")
    ter.add_argument("--preset", required=True)
    ter.add_argument("--seed", type=int, default=0)
    ter.add_argument("--out", required=True)
    ter.set_defaults(func=_terrain)

    fault_help = "JOINT:locked[:Q_CEN|:hold], JOINT:weakened[:K_TAU] or none"
    ev = sub.add_parser("eval", help="measure a checkpoint as the paper does")
    ev = ev.add_subparsers(dest="what", required=True)
    ea = ev.add_parser("ate", help="paper Table III: tracking error, survival and fault estimation per scenario")
    ea.add_argument("--checkpoint", required=True)
    ea.add_argument("--num-envs", type=int, default=100)
    ea.add_argument("--terrain", default="fractal", help="terrain preset (default fractal: 0.12 m everywhere)")
    ea.add_argument("--command", default="1.0,0,0", help="vx,vy,yaw in m/s, m/s, rad/s (default 1.0,0,0)")
    ea.add_argument("--seconds", type=float, default=10.0, help="simulated time per scenario (default 10)")
    ea.add_argument("--scenario", action="append", metavar="SPEC",
                    help=f"{fault_help}; repeat for several (default: none and each joint locked and weakened)")
    ea.add_argument("--fault-onset", type=float, default=0.0, metavar="SECONDS",
                    help="when the faults set in (default 0: from the start, as the paper measures)")
    ea.add_argument("--seed", type=int, default=0)
    ea.add_argument("--threads", type=int, help="simulator threads (default 0: every core)")
    ea.add_argument("--json", metavar="FILE.json")
    ea.add_argument("--markdown", metavar="FILE.md")
    ea.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a TaskCfg field")
    ea.add_argument("--true-inputs", default="", metavar="NAMES",
                    help="feed the policy the true lin_vel and/or fault (comma-separated) instead of its estimates")
    ea.set_defaults(func=_eval_ate)
    et = ev.add_parser("transition", help="paper Fig. 6: a joint fails in mid-walk")
    et.add_argument("--checkpoint", required=True)
    et.add_argument("--out", required=True, metavar="FIG.png")
    et.add_argument("--json", metavar="FILE.json")
    et.add_argument("--fault", default="FR_calf:locked", help=f"{fault_help} (default FR_calf:locked)")
    et.add_argument("--onset", type=float, default=3.0, help="seconds until the fault (default 3)")
    et.add_argument("--seconds", type=float, default=8.0, help="simulated time (default 8)")
    et.add_argument("--command", default="0.7,0,0", help="vx,vy,yaw (default 0.7,0,0)")
    et.add_argument("--seed", type=int, default=0)
    et.add_argument("--threads", type=int, help="simulator threads (default 0: every core)")
    et.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a TaskCfg field")
    et.set_defaults(func=_eval_transition)

    plot = sub.add_parser("plot", help="figures from training runs").add_subparsers(dest="what", required=True)
    pc = plot.add_parser("curves", help="paper Fig. 5: learning curves of several runs in one figure")
    pc.add_argument("runs", nargs="+", metavar="RUN_DIR", help="legged-fault train run folders")
    pc.add_argument("--out", required=True, metavar="FIG.png")
    pc.add_argument("--by-variant", action="store_true",
                    help="one line per variant (the variant in each run's config.yaml): the mean over its runs, "
                         "in a band from the lowest run to the highest")
    pc.add_argument("--tag", action="append", metavar="TAG",
                    help="a panel of this logged tag (repeatable; e.g. Curriculum/fault_k_low) "
                         "instead of Fig. 5's three")
    pc.set_defaults(func=_plot_curves)

    pl = sub.add_parser("play", help="watch a checkpoint: a rerun recording (--rerun) or MuJoCo's viewer (--viewer)")
    pl.add_argument("--checkpoint", required=True)
    pl.add_argument("--rerun", metavar="OUT.rrd", help="write a recording to open with `rerun OUT.rrd`")
    pl.add_argument("--viewer", action="store_true", help="MuJoCo's interactive viewer (needs a display)")
    pl.add_argument("--num-envs", type=int, default=1)
    pl.add_argument("--seconds", type=float, default=10.0, help="simulated time of a recording (default 10)")
    pl.add_argument("--fault", action="append", default=[], metavar="SPEC", help=f"{fault_help}; repeatable")
    pl.add_argument("--fault-onset", type=float, default=0.0, metavar="SECONDS")
    pl.add_argument("--command", default="1.0,0,0", help="vx,vy,yaw (default 1.0,0,0)")
    pl.add_argument("--terrain", default="flat", help="terrain preset (default flat)")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a TaskCfg field")
    pl.set_defaults(func=_play)

    ex = sub.add_parser("export", help="one deployable file (ONNX or TorchScript) and its metadata contract")
    ex.add_argument("--checkpoint", required=True)
    ex.add_argument("--format", required=True, choices=("onnx", "jit"))
    ex.add_argument("--out", required=True, metavar="DIR")
    ex.set_defaults(func=_export)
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
