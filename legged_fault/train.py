"""Train a variant: `legged-fault train ...`, or `torchrun --nproc_per_node=K -m legged_fault.cli train ...`.

An experiment is a YAML file of TrainCfg overrides (experiments/NAME.yaml; `extends: NAME` takes
another's first); the command line overrides it in turn. Each run folder holds the checkpoints
model_<iteration>.pt, the tensorboard events, the resolved config (config.yaml) and the code
version (version.txt). An experiment's `stages` are runs trained first, in subfolders of its own:
a kickstart teacher, say, whose last checkpoint the run itself then learns from.
"""

from __future__ import annotations

import copy
import os
import re
import subprocess
from collections.abc import Collection
from dataclasses import dataclass, field, replace
from pathlib import Path

import torch
import yaml

import legged_fault
from legged_fault import EXPERIMENTS
from legged_fault.atomic_io import write_atomic
from legged_fault.config import (
    ConfigError,
    apply_overrides,
    field_names,
    flatten,
    lookup,
    override,
    parse_value,
    split_pair,
    to_plain,
)
from legged_fault.envs.locomotion_env import TaskCfg
from legged_fault.runners.kickstart import KickstartCfg
from legged_fault.runners.variants import AlgorithmCfg, check_variant, history_length, phases, train_cfg, use_bfloat16

DEFAULT_EXPERIMENT = "cpu"


@dataclass
class StageCfg:
    """A run trained before the experiment's own, in <log_dir>/<folder>. It takes the experiment's
    settings without its stages and its kickstart teacher, `set` on top; a stage whose folder an
    earlier stage trained goes on from that stage's settings (a resume with `set` on top)."""
    folder: str
    max_iterations: int  # the folder's iterations when the stage ends
    set: dict = field(default_factory=dict)  # TrainCfg overrides by dotted key

    def __post_init__(self) -> None:
        if not isinstance(self.folder, str) or Path(self.folder).name != self.folder or self.folder in ("", ".", ".."):
            raise ConfigError(f"stages: folder {self.folder!r} must be a plain folder name, e.g. calf_teacher")
        if not isinstance(self.max_iterations, int) or self.max_iterations < 1:
            raise ConfigError(f"stages: {self.folder}: max_iterations must be an integer >= 1, "
                              f"got {self.max_iterations!r}")
        if not isinstance(self.set, dict):
            raise ConfigError(f"stages: {self.folder}: set must map dotted config keys to values")


STAGE_KEYS = field_names(StageCfg)


@dataclass
class TrainCfg:
    variant: str = "dreamflex"
    max_iterations: int | None = None  # per phase for `kim`; each experiment file sets its own
    seed: int = 0
    log_dir: str = "runs/dreamflex"
    device: str = "cpu"
    task: TaskCfg = field(default_factory=TaskCfg)
    algorithm: AlgorithmCfg = field(default_factory=AlgorithmCfg)
    stages: list[StageCfg] = field(default_factory=list)  # trained first, in order (StageCfg)

    def __post_init__(self) -> None:
        check_variant(self.variant)
        if self.max_iterations is not None and not (isinstance(self.max_iterations, int) and self.max_iterations >= 1):
            raise ConfigError(f"max_iterations must be an integer >= 1, got {self.max_iterations!r}")
        if not isinstance(self.stages, list):
            raise ConfigError("stages is a list of {folder, max_iterations, set}, set in an experiment file")
        for i, stage in enumerate(self.stages):
            if isinstance(stage, dict):
                unknown = set(stage) - set(STAGE_KEYS)
                if unknown:
                    raise ConfigError(f"stages[{i}]: unknown key {sorted(unknown)[0]!r}; "
                                      f"allowed: {', '.join(STAGE_KEYS)}")
                self.stages[i] = StageCfg(**stage)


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


# keys that an earlier run's config.yaml (or an experiment file written for it) may hold and this version
# has not, each with the value this version always runs (None: derived, any value): one at that
# value is dropped, one at another refused
RETIRED_KEYS = {
    "task.sim.seed": None,  # the task's seed, since the task passes it to its simulator
    "task.straight_commands_climb": True,  # holding straight-ahead episodes off the terrain levels
    "task.rewards.fall_penalty": 0.0,  # a cost added on a fall's step
    "task.rewards.fall_penalty_from_step": 0,
    "task.rewards.terms.foot_clearance.params.terrain_relative": False,  # clearance above the terrain
    "task.faults.hard_fault_share": 0.0,  # a share of the faulty-joint draw that follows its falls
    "task.faults.hard_fault_power": 1.0,
    "task.faults.hard_fault_measure": "falls",
    "algorithm.estimator.bootstrap_iterations": 0,  # the true v_t, f_t fed to the policy at first
    # tried by the limp-motor study (docs/lab_notebook/limp_motors.md) or before it, and not kept
    "task.terrain_levels_by_fault": False,  # faulty episodes on terrain levels of their own
    "task.rewards.only_positive": True,  # the step reward's clip at 0
    "task.rewards.negative_sigma": 0.0,  # exp(penalties) in the clip's place
    "task.rewards.terms.faulty_leg_joint_motion.params.tracking": False,  # (q - q_des)^2 in place of q_def
    "task.faults.pacing": "joint",  # one test of all faulty episodes widens both fault ranges
}


def load_experiment(name: str, overrides: dict | None = None, given: Collection[str] | None = None) -> TrainCfg:
    """TrainCfg from an experiment YAML, then `overrides` (dotted keys) on top; validated, with the
    task settings a run derives set from their sources (`derived`). `given`, the keys a user set
    (default: the file's and the overrides'), may hold a derived key only at its derived value."""
    held = _drop_retired(_experiment_overrides(name), name)
    overrides = _drop_retired(overrides or {}, "--set", derived_too=False)  # a derived one is an unknown key
    cfg = TrainCfg()
    apply_overrides(cfg, held | overrides)
    if cfg.max_iterations is None:
        raise ConfigError(f"experiment {name!r} sets no max_iterations: add `max_iterations: N` to it "
                          "or pass --max-iterations N")
    derive(cfg, held.keys() | overrides.keys() if given is None else given)
    return cfg


def _drop_retired(settings: dict, source: str, derived_too: bool = True, prefix: str = "") -> dict:
    """`settings` without RETIRED_KEYS (but the derived ones, unless `derived_too`); one at a value
    other than the one this version runs is refused. `prefix` + a key is its TrainCfg key."""
    retired = {key for key, value in RETIRED_KEYS.items() if derived_too or value is not None}
    for key in [key for key in settings if prefix + key in retired]:
        value, always = settings[key], RETIRED_KEYS[prefix + key]
        if isinstance(value, str) and always is not None:  # --set's text, read as a value of its type
            value = parse_value(key, value, always)
        if always is not None and value != always:
            raise ConfigError(f"{source} sets {key}={value}, a setting this version no longer has (it always runs "
                              f"{always}): remove it, or use the version that has it (a run's "
                              "version.txt names its commit)")
    return {key: value for key, value in settings.items() if prefix + key not in retired}


def task_overrides(pairs: list[str]) -> list[str]:
    """The `key=value` pairs of a TaskCfg (eval, rollout, play, bench env --set), screened for retired
    keys as a run's are."""
    kept = _drop_retired(dict(map(split_pair, pairs)), "--set", derived_too=False, prefix="task.")
    return [f"{key}={value}" for key, value in kept.items()]


def derived(cfg: TrainCfg) -> dict[str, str]:
    """The task settings a training run sets from its own, each key -> the key it comes from."""
    out = {"task.seed": "seed", "task.device": "device",
           # the failure curriculum updates once an iteration
           "task.faults.update_interval": "algorithm.num_steps_per_env"}
    if history_length(cfg.variant) is not None:
        out["task.observations.history_length"] = "variant"
    return out


def derive(cfg: TrainCfg, given: Collection[str] = ()) -> None:
    """Set each derived task setting from its source; one of `given` at another value is a conflict."""
    for key, source in derived(cfg).items():
        value = history_length(cfg.variant) if source == "variant" else lookup(cfg, source)
        if key in given and lookup(cfg, key) != value:
            raise ConfigError(f"{key} is {lookup(cfg, key)!r} but a training run sets it from {source} "
                              f"({lookup(cfg, source)!r} gives {value!r}): set {source} instead, or leave {key} out")
        override(cfg, key, value)


def _experiment_overrides(name: str, seen: tuple[Path, ...] = ()) -> dict:
    """An experiment file's settings as dotted keys, over those of the experiment it extends."""
    path = experiment_path(name)
    if path.resolve() in seen:
        raise ConfigError(f"experiment {name!r} extends itself (through {' -> '.join(map(str, seen))})")
    data = yaml.safe_load(path.read_text()) or {}
    data.pop("sweep", None)  # a sweep file's own section (legged_fault.sweep)
    parent = data.pop("extends", None)
    if parent and Path(str(parent)).suffix in (".yaml", ".yml"):  # a file beside this one
        parent = path.parent / str(parent)
    base = _experiment_overrides(str(parent), (*seen, path.resolve())) if parent else {}
    return base | flatten(data)


def stage_cfgs(cfg: TrainCfg) -> list[TrainCfg]:
    """The settings of each of cfg's stages, in order, every one checked before the first trains."""
    start = copy.deepcopy(cfg)
    start.stages, start.algorithm.kickstart = [], KickstartCfg()
    latest: dict[str, TrainCfg] = {}
    out = []
    for stage in cfg.stages:
        if stage.folder in latest and stage.max_iterations <= latest[stage.folder].max_iterations:
            raise ConfigError(f"stages: {stage.folder} goes on to {stage.max_iterations} iterations, not past "
                              f"the {latest[stage.folder].max_iterations} of its earlier stage")
        own = copy.deepcopy(latest.get(stage.folder, start))
        try:
            placed = {"max_iterations", "log_dir"} & stage.set.keys()
            if placed:
                raise ConfigError(f"{sorted(placed)[0]} is the stage's own (its folder and max_iterations), "
                                  "not a `set` key")
            apply_overrides(own, stage.set | {"max_iterations": stage.max_iterations,
                                              "log_dir": str(Path(cfg.log_dir) / stage.folder)})
            derive(own, stage.set.keys())
        except ConfigError as exc:
            raise ConfigError(f"stages: {stage.folder}: {exc}") from None
        if own.stages:
            raise ConfigError(f"stages: {stage.folder}: a stage has no stages of its own")
        latest[stage.folder] = own
        out.append(own)
    return out


def run_folders(cfg: TrainCfg) -> list[Path]:
    """Every folder the run trains in: its stages' and its phases'."""
    return list(dict.fromkeys([Path(s.log_dir) for s in stage_cfgs(cfg)] + list(phase_dirs(cfg).values())))


def iterations_left(cfg: TrainCfg) -> int:
    """Iterations cfg's stages and phases have still to train, by their folders' checkpoints."""
    ends = {Path(s.log_dir): s.max_iterations for s in stage_cfgs(cfg)}  # a folder's last stage sets its end
    found = [checkpoints(folder) for folder in phase_dirs(cfg).values()]
    return (sum(max(0, end - trained(folder)) for folder, end in ends.items())
            + sum(_phase_left(found, i, cfg.max_iterations) for i in range(len(found))))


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


def checkpoints(folder: str | Path) -> list[Path]:
    found = [(int(m.group(1)), p) for p in Path(folder).glob("model_*.pt")
             if (m := re.fullmatch(r"model_(\d+)\.pt", p.name))]
    return [p for _, p in sorted(found)]


def _iterations(found: list[Path]) -> int:
    """Iterations trained by the last of these sorted checkpoints (0 without one)."""
    return int(found[-1].stem.removeprefix("model_")) + 1 if found else 0


def _phase_left(found: list[list[Path]], i: int, max_iterations: int) -> int:
    """Iterations phase i has still to train, by each phase's sorted checkpoints `found`: none once
    a later phase has begun (kim's teacher once its student has)."""
    return 0 if any(found[i + 1:]) else max(0, max_iterations - _iterations(found[i]))


def trained(folder: str | Path) -> int:
    """Iterations trained by the last checkpoint in folder (0 without one)."""
    return _iterations(checkpoints(folder))


def phase_dirs(cfg: TrainCfg) -> dict[str, Path]:
    """Each training phase's checkpoint folder, in order (kim's teacher in DIR/teacher)."""
    log_dir = Path(cfg.log_dir)
    return {p: log_dir / "teacher" if p == "teacher" else log_dir for p in phases(cfg.variant)}


def resume_cfg(folder: str, overrides: dict, more: int | None = None) -> TrainCfg:
    """The settings a resume of `folder` runs with: the run's own config.yaml, `overrides` on top.
    It trains on to the run's planned max_iterations, or with `more`, that many past its latest phase."""
    config = Path(folder) / "config.yaml"
    if not config.is_file():
        raise ConfigError(f"nothing to resume: {folder} has no config.yaml (the run folder of `legged-fault train`)")
    # the run's settings, not the user's: derived ones follow their sources' overrides
    cfg = load_experiment(str(config), overrides | {"log_dir": str(folder)}, given=overrides.keys())
    if more is not None:
        cfg.max_iterations = max(trained(d) for d in phase_dirs(cfg).values()) + more
    return cfg


def _rank() -> tuple[int, int, int]:
    return int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0")), int(os.getenv("WORLD_SIZE", "1"))


def _write_text(path: Path, text: str) -> None:
    write_atomic(path, lambda f: f.write(text.encode()))


def _keep_changed_config(config: Path, plain: dict, until: str) -> None:
    """A resume with other settings (`--set`) says which, and keeps the config the earlier
    iterations ran with as config_until_<iteration>.yaml. Where and how long are not settings."""
    text = config.read_text()
    before, after = flatten(yaml.safe_load(text)), flatten(plain)
    changed = [f"{k}: {before.get(k)} -> {after.get(k)}" for k in after | before
               if k not in ("log_dir", "max_iterations") and before.get(k) != after.get(k)]
    if changed:
        print("resuming with changed settings: " + "; ".join(changed))
        _write_text(config.with_name(f"config_until_{until}.yaml"), text)


def train(cfg: TrainCfg, resume: bool = False) -> list[Path]:
    """Train cfg's stages, then cfg.variant to cfg.max_iterations per phase; a resume goes on from
    the last checkpoint of the stage or phase it stopped in. Returns the final checkpoint of each phase."""
    log_dir = str(cfg.log_dir)
    cfg.algorithm.kickstart.teacher = cfg.algorithm.kickstart.teacher.replace("{log_dir}", log_dir)
    stages = stage_cfgs(cfg)
    if not stages:
        return _train_run(cfg, resume)
    own = [d for d in phase_dirs(cfg).values() if checkpoints(d)]
    held = [Path(s.log_dir) for s in stages if checkpoints(s.log_dir)]
    _check_resume(resume, next(iter(own + held), None), f"{log_dir} or its stages' folders")
    teacher = cfg.algorithm.kickstart.teacher
    finals = {Path(s.log_dir) / f"model_{s.max_iterations - 1}.pt" for s in stages}
    if teacher and Path(teacher) not in finals and not Path(teacher).is_file():
        raise ConfigError(f"kickstart teacher {teacher!r} is neither a file nor the last checkpoint of a stage "
                          f"({', '.join(sorted(map(str, finals)))})")
    if teacher:
        train_cfg(cfg.variant, cfg.algorithm, phases(cfg.variant)[-1], cfg.device)  # refuses a variant it cannot teach
    if not own and _rank()[0] == 0:  # the run's own config first, so that a run killed in a stage resumes
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        _write_text(Path(log_dir) / "config.yaml", yaml.safe_dump(to_plain(cfg), sort_keys=False))
    if _rank()[0] == 0:
        print(f"{log_dir}: {iterations_left(cfg)} iterations to train, {len(stages)} stages first", flush=True)
    for i, stage in enumerate(stages):
        if trained(stage.log_dir) < stage.max_iterations:
            if _rank()[0] == 0:
                print(f"stage {i + 1}/{len(stages)}: {stage.log_dir} to {stage.max_iterations} iterations", flush=True)
            _train_run(stage, resume=bool(checkpoints(stage.log_dir)))
    return _train_run(cfg, resume=bool(own))


def _check_resume(resume: bool, held: Path | str | None, where: str) -> None:
    """A fresh run refuses a folder `held` that holds checkpoints; a resume needs one in `where`."""
    if not resume and held:
        raise ConfigError(f"{held} already holds checkpoints: pass --resume to continue, or another --log-dir")
    if resume and not held:
        raise ConfigError(f"nothing to resume: no model_<iteration>.pt in {where}")


def _train_run(cfg: TrainCfg, resume: bool) -> list[Path]:
    """One run without stages: cfg.variant to cfg.max_iterations per phase."""
    from legged_fault.envs.locomotion_env import FaultLocomotionEnv
    from legged_fault.runners.kickstart import load_teacher
    from legged_fault.runners.runner import FaultRunner, check_checkpoint, obs_layout, read_checkpoint

    rank, local_rank, world = _rank()
    device = f"cuda:{local_rank}" if cfg.device.startswith("cuda") and world > 1 else cfg.device
    log_dir, folders = Path(cfg.log_dir), phase_dirs(cfg)
    names = list(folders)
    found = {p: checkpoints(d) for p, d in folders.items()}  # as the run starts
    _check_resume(resume, log_dir if any(found.values()) else None, str(log_dir))
    if resume and _iterations(found[names[-1]]) >= cfg.max_iterations:
        raise ConfigError(f"{log_dir} has trained its {cfg.max_iterations} iterations: "
                          "pass --max-iterations K to train K more")
    torch.manual_seed(cfg.seed + rank)
    env = FaultLocomotionEnv(replace(cfg.task, device=device, seed=cfg.seed + rank))  # each rank its own envs
    if cfg.algorithm.mirror_augmentation:
        env.mirror  # noqa: B018 (a term without a mirror fails here, before any training)
    if resume:  # another variant or observation layout is refused before the run folder changes
        phase, last = [(p, c[-1]) for p, c in found.items() if c][-1]
        check_checkpoint(read_checkpoint(str(last)), str(last), cfg.variant, phase, obs_layout(env.get_observations()),
                         resume=True)
    if cfg.algorithm.kickstart.teacher:  # so are a teacher of other observations and a variant it cannot teach
        train_cfg(cfg.variant, cfg.algorithm, names[-1], device)  # refuses a variant without an estimator
        load_teacher(cfg.algorithm.kickstart, env.get_observations(), device)
    if rank == 0:
        log_dir.mkdir(parents=True, exist_ok=True)
        config, plain = log_dir / "config.yaml", to_plain(cfg)
        if resume and config.is_file():
            _keep_changed_config(config, plain, last.stem.removeprefix("model_"))
        _write_text(config, yaml.safe_dump(plain, sort_keys=False))
        version, now = log_dir / "version.txt", code_version()
        if resume and version.is_file() and version.read_text() != now:  # the earlier iterations' code, kept
            _write_text(version.with_name(f"version_until_{last.stem.removeprefix('model_')}.txt"), version.read_text())
        _write_text(version, now)
    if rank == 0 and cfg.algorithm.mixed_precision == "auto":
        print(f"algorithm.mixed_precision=auto: {'bfloat16' if use_bfloat16('auto', device) else 'float32'} "
              f"updates on {device}")
    finals = []
    for i, (phase, folder) in enumerate(folders.items()):
        own = found[phase]
        if own and not _phase_left(list(found.values()), i, cfg.max_iterations):
            finals.append(own[-1])
            continue
        runner = FaultRunner(env, train_cfg(cfg.variant, cfg.algorithm, phase, device),
                             str(folder) if rank == 0 else None, device, cfg.variant, phase)
        runner.add_git_repo_to_log(legged_fault.__file__)
        if own:
            runner.load(str(own[-1]))
        elif phase == "student":
            runner.load_teacher(str(checkpoints(folders["teacher"])[-1]))
        runner.learn(cfg.max_iterations - runner.current_learning_iteration)
        finals.append(folder / f"model_{runner.current_learning_iteration}.pt")
    return finals
