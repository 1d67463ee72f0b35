"""Train a variant: `legged-fault train ...`, or `torchrun --nproc_per_node=K -m legged_fault.train ...`.

An experiment is a YAML file of TrainCfg overrides (experiments/NAME.yaml); the command line
overrides it in turn. Each run folder holds the checkpoints model_<iteration>.pt, the
tensorboard events, the resolved config (config.yaml) and the code version (version.txt).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import torch
import yaml

import legged_fault
from legged_fault.config import ConfigError, apply_overrides, flatten, to_plain
from legged_fault.envs.locomotion_env import TaskCfg
from legged_fault.runners.variants import AlgorithmCfg, check_variant, history_length, phases, train_cfg, use_bfloat16

EXPERIMENTS = Path(legged_fault.__file__).resolve().parent.parent / "experiments"
DEFAULT_EXPERIMENT = "cpu"


@dataclass
class TrainCfg:
    variant: str = "dreamflex"
    max_iterations: int = 1500  # per phase for `kim`
    seed: int = 0
    log_dir: str = "runs/dreamflex"
    device: str = "cpu"
    task: TaskCfg = field(default_factory=TaskCfg)
    algorithm: AlgorithmCfg = field(default_factory=AlgorithmCfg)

    def __post_init__(self) -> None:
        check_variant(self.variant)
        if self.max_iterations < 1:
            raise ConfigError(f"max_iterations must be >= 1, got {self.max_iterations}")


def experiment_path(name: str) -> Path:
    path = Path(name)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ConfigError(f"experiment file {name!r} does not exist")
        return path
    path = EXPERIMENTS / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in EXPERIMENTS.glob("*.yaml"))
        raise ConfigError(f"unknown experiment {name!r}; allowed: {', '.join(known)} or a path to a .yaml file")
    return path


def load_experiment(name: str, overrides: dict | None = None) -> TrainCfg:
    """TrainCfg from an experiment YAML, then `overrides` (dotted keys) on top; validated."""
    data = yaml.safe_load(experiment_path(name).read_text()) or {}
    data.pop("sweep", None)  # a sweep file's own section (legged_fault.sweep)
    cfg = TrainCfg()
    apply_overrides(cfg, flatten(data) | (overrides or {}))
    return cfg


def code_version() -> str:
    root = Path(legged_fault.__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return f"legged_fault {legged_fault.__version__} (not a git checkout)\n"
    return f"legged_fault {legged_fault.__version__}\ncommit {commit}{' (with local changes)' if dirty else ''}\n"


def checkpoints(folder: str) -> list[Path]:
    found = [(int(m.group(1)), p) for p in Path(folder).glob("model_*.pt") if (m := re.fullmatch(r"model_(\d+)\.pt", p.name))]
    return [p for _, p in sorted(found)]


def _rank() -> tuple[int, int, int]:
    return int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0")), int(os.getenv("WORLD_SIZE", "1"))


def _keep_changed_config(config: Path, plain: dict, until: str) -> None:
    """A resume with other settings (`--set`) says which, and keeps the config the earlier
    iterations ran with as config_until_<iteration>.yaml. Where and how long are not settings."""
    before, after = flatten(yaml.safe_load(config.read_text())), flatten(plain)
    changed = [f"{k}: {before.get(k)} -> {after.get(k)}" for k in after | before
               if k not in ("log_dir", "max_iterations") and before.get(k) != after.get(k)]
    if changed:
        print("resuming with changed settings: " + "; ".join(changed))
        config.rename(config.with_name(f"config_until_{until}.yaml"))


def train(cfg: TrainCfg, resume: bool = False) -> list[Path]:
    """Train cfg.variant; returns the final checkpoint of each phase."""
    from legged_fault.envs.locomotion_env import FaultLocomotionEnv
    from legged_fault.runners.runner import FaultRunner

    rank, local_rank, world = _rank()
    device = f"cuda:{local_rank}" if cfg.device.startswith("cuda") and world > 1 else cfg.device
    log_dir = Path(cfg.log_dir)
    phase_dirs = {p: str(log_dir / "teacher") if p == "teacher" else str(log_dir) for p in phases(cfg.variant)}
    if not resume and any(checkpoints(d) for d in phase_dirs.values()):
        raise ConfigError(f"{log_dir} already holds checkpoints: pass --resume to continue, or another --log-dir")
    if resume and not any(checkpoints(d) for d in phase_dirs.values()):
        raise ConfigError(f"nothing to resume: no model_<iteration>.pt in {log_dir}")
    cfg.task.device, cfg.task.seed = device, cfg.seed + rank  # each rank steps its own envs
    cfg.task.faults.update_interval = cfg.algorithm.num_steps_per_env  # the failure curriculum: once an iteration
    cfg.task.observations.history_length = history_length(cfg.variant, cfg.task.observations.history_length)
    torch.manual_seed(cfg.seed + rank)
    env = FaultLocomotionEnv(cfg.task)
    if cfg.algorithm.mirror_augmentation:
        env.mirror  # noqa: B018 (a term without a mirror fails here, before any training)
    if rank == 0:
        log_dir.mkdir(parents=True, exist_ok=True)
        config, plain = log_dir / "config.yaml", to_plain(cfg)
        if resume and config.is_file():
            last = [c for d in phase_dirs.values() for c in checkpoints(d)][-1]
            _keep_changed_config(config, plain, last.stem.removeprefix("model_"))
        config.write_text(yaml.safe_dump(plain, sort_keys=False))
        (log_dir / "version.txt").write_text(code_version())
    if rank == 0 and cfg.algorithm.mixed_precision == "auto":
        print(f"algorithm.mixed_precision=auto: {'bfloat16' if use_bfloat16('auto', device) else 'float32'} "
              f"updates on {device}")
    finals = []
    for phase, folder in phase_dirs.items():
        runner = FaultRunner(env, train_cfg(cfg.variant, cfg.algorithm, phase, device), folder if rank == 0 else None,
                             device, cfg.variant, phase)
        runner.add_git_repo_to_log(legged_fault.__file__)
        own = checkpoints(folder)
        if resume and own:
            runner.load(str(own[-1]))
        elif phase == "student":
            runner.load_teacher(str(checkpoints(phase_dirs["teacher"])[-1]))
        runner.learn(cfg.max_iterations)
        finals.append(Path(folder) / f"model_{runner.current_learning_iteration}.pt")
    return finals


def main(argv: list[str] | None = None) -> int:
    """`python -m legged_fault.train` (torchrun) shares the `legged-fault train` arguments."""
    from legged_fault.cli import main as cli_main

    return cli_main(["train", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
