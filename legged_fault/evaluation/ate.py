"""`legged-fault eval ate`: the protocol of paper Table III, absolute tracking error per fault scenario.

By default: 100 envs on the `fractal` terrain (0.12 m everywhere), commanded 1.0 m/s forward for
10 s, all in one scenario at a time: no fault, then a locked joint (q_cen = default angle) and a
weakened motor (k_tau = 0) on each of the 12 joints. Pushes are off, observation noise is on. All
scenarios run at once, in one env of one block of robots per scenario, each block's draws seeded
anew from the seed (FaultLocomotionEnv.replicate), so every scenario starts from the same spawn
spots (tiles of random rows and the columns in turn, spawn noise, random heading) and physical
variation (training's randomisation), and the same seed gives the same table.

Per scenario, over envs (mean and 95% interval): the ATE (metrics.absolute_tracking_error: a fallen
robot counts |c| from its fall on), the ATE while up (metrics.ate_alive: each robot's steps before
its fall, over the robots up for at least one step), the survival rate, and over the last 90% of
the run (the last 9 s of 10; with `--fault-onset`, from the onset if later) while the env is up:
fault-vector F1, exact-match rate and false-positive rate of the estimate (variants that estimate f_t).
"""

from __future__ import annotations

import inspect
import json
import statistics
import sys
import time

import numpy as np
import torch

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, check_out_path
from legged_fault.envs.commands import parse_command
from legged_fault.envs.faults import FaultScenario
from legged_fault.envs.locomotion_env import TaskCfg
from legged_fault.envs.robot import JOINT_KINDS, JOINT_NAMES, LEGS
from legged_fault.evaluation.protocol import eval_task, finite_or_none, rollout_checkpoint, scenario
from legged_fault.metrics import (
    absolute_tracking_error,
    alive,
    ate_alive,
    false_positive_rate,
    fault_metrics,
    mean_ci95,
    survival_rate,
)
from legged_fault.runners.policy_io import history_frames, layout_policy, read_policy_checkpoint

DEFAULT_SCENARIOS = ("none", *(f"{j}:locked" for j in JOINT_NAMES), *(f"{j}:weakened" for j in JOINT_NAMES))
SETTLE_FRACTION = 0.1  # the fault metrics skip the run's first tenth (1 s of 10): the estimator's start-up
FAULT_SCORES = ("fault_f1", "fault_exact", "false_positive_rate")
FAULT_KINDS = ("locked", "weakened")
TABLE_COLUMNS = tuple(f"{kind} {end} {part}" for kind in FAULT_KINDS for end in ("front", "rear")
                      for part in JOINT_KINDS)
MEAN_COLUMNS = ("locked mean", "weakened mean", "mean")  # table_columns' means after the 12 columns
# evaluate_ate's protocol keywords a sweep file may set (`sweep.eval`) and their YAML types
EVAL_OPTIONS = {"num_envs": (int, "an integer"), "terrain": (str, "a terrain preset"),
                "command": (str, "vx,vy,yaw"), "seconds": ((int, float), "a number"),
                "scenarios": (list, "a list of scenario specs"), "seed": (int, "an integer"),
                "onset": ((int, float), "a number of seconds"),
                "overrides": (list, "a list of KEY=VALUE TaskCfg overrides")}


def _summary(values: torch.Tensor) -> tuple[float | None, float | None]:
    """Mean and 95% half-width over the envs where the value is defined."""
    finite = values[values.isfinite()].tolist()
    if not finite:
        return None, None
    mean, half = mean_ci95(finite)
    return finite_or_none(mean), finite_or_none(half)


def scenario_result(name: str, faults: FaultScenario, arrays: dict[str, np.ndarray]) -> dict:
    """The metrics of one scenario's rollout arrays (legged_fault.rollout)."""
    trace = {key: torch.from_numpy(value) for key, value in arrays.items()}
    done = trace["done"]
    fault = faults.faults[0] if faults.faults else None
    result = {"name": name, "joint": JOINT_NAMES[fault.joint] if fault else None,
              "kind": fault.kind if fault else "none", "num_envs": int(done.shape[1])}
    result["ate"], result["ate_ci95"] = _summary(absolute_tracking_error(trace["base_lin_vel"], trace["command"], done))
    # over the robots up for at least one step (null if none); equal to the ATE where none falls
    result["ate_alive"], result["ate_alive_ci95"] = _summary(ate_alive(trace["base_lin_vel"], trace["command"], done))
    result["survival"] = survival_rate(done)
    scores: dict[str, torch.Tensor] = {}
    if "fault_estimate" in trace:
        settle = max(SETTLE_FRACTION * float(trace["time"][-1]), faults.onset)  # after a mid-walk onset too
        window = ((trace["time"] > settle)[:, None] & alive(done)).T  # (N, T): after start-up, while up
        prob, truth = trace["fault_estimate"].transpose(0, 1), trace["fault"].transpose(0, 1)  # (N, T, 12)
        scores = fault_metrics(prob, truth, window) | {"false_positive_rate": false_positive_rate(prob, truth, window)}
        if fault is None:
            del scores["fault_f1"]  # undefined without a failed joint: exact match and false positives say it
    for key in FAULT_SCORES:
        result[key], result[f"{key}_ci95"] = _summary(scores[key]) if key in scores else (None, None)
    return result


def _cell(mean: float | None, half: float | None = None, digits: int = 3) -> str:
    if mean is None:
        return "-"
    return f"{mean:.{digits}f}" + ("" if half is None else f" +- {half:.{digits}f}")


def table_columns(report: dict, key: str = "ate") -> dict[str, float | None]:
    """One report's `key` (a scenario metric: ate, ate_alive, survival, fault_f1) in Table III's layout:
    the 12 columns (TABLE_COLUMNS: locked / weakened x front / rear x hip / thigh / calf, left and right
    averaged), then its means over the locked, the weakened and all fault scenarios (MEAN_COLUMNS).
    None where a scenario of the column or mean was not run or has no value."""
    values = {(r["joint"], r["kind"]): r[key] for r in report["scenarios"] if r["joint"]}
    out: dict[str, float | None] = {}
    for kind in FAULT_KINDS:
        for end, legs in (("front", LEGS[:2]), ("rear", LEGS[2:])):
            for part in JOINT_KINDS:
                out[f"{kind} {end} {part}"] = _mean([values.get((f"{leg}_{part}", kind)) for leg in legs])
    for kind, name in zip(FAULT_KINDS, MEAN_COLUMNS):
        out[name] = _mean([v for (_, k), v in values.items() if k == kind] or [None])
    out[MEAN_COLUMNS[-1]] = _mean(list(values.values()) or [None])
    return out


def _mean(values: list[float | None]) -> float | None:
    return None if None in values else statistics.fmean(values)


def paper_table(report: dict) -> list[str]:
    """Table III's layout: locked / weakened x front / rear x hip / thigh / calf, left and right averaged."""
    columns = table_columns(report)
    header = ["ATE (m/s)", *TABLE_COLUMNS, "mean"]
    row = [report["variant"], *(_cell(columns[name]) for name in TABLE_COLUMNS), _cell(report["mean_ate"])]
    return ["| " + " | ".join(header) + " |", "|---" * len(header) + "|", "| " + " | ".join(row) + " |"]


def scenario_table(results: list[dict]) -> list[str]:
    lines = ["| scenario | ATE (m/s) | ATE while up (m/s) | survival | fault F1 | exact match | false positives |",
             "|---" * 7 + "|"]
    for r in results:
        cells = [_cell(r["ate"], r["ate_ci95"]), _cell(r["ate_alive"], r["ate_alive_ci95"]),
                 _cell(r["survival"], digits=2)]
        cells += [_cell(r[key], r[f"{key}_ci95"]) for key in FAULT_SCORES]
        lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    return lines


def markdown(report: dict) -> str:
    p = report["protocol"]
    title = (f"ATE of {report['checkpoint']} ({report['variant']}, iteration {report['iteration']}): "
             f"{p['num_envs']} envs, terrain {p['terrain']}, command {p['command']}, {p['seconds']} s; "
             "mean +- 95% interval over envs")
    if p.get("onset"):
        title += f"; the faults set in at {p['onset']} s"
    if p["true_inputs"]:
        title += f"; the policy fed the true {', '.join(p['true_inputs'])} instead of its estimates"
    lines = [title, "", *paper_table(report), "", *scenario_table(report["scenarios"])]
    return "\n".join(lines) + "\n"


def ate_task(frames: int, num_envs: int, terrain: str, seconds: float, seed: int, overrides: list[str] | None,
             scenarios: list[str] | None, onset: float = 0.0) -> tuple[TaskCfg, list[str], list[FaultScenario]]:
    """The evaluation task of a policy reading `frames` observations, checked, with the scenarios'
    names (default: DEFAULT_SCENARIOS) and their parsed faults, which set in `onset` s into the run."""
    if not 0 <= onset < seconds:
        raise ConfigError(f"--fault-onset {onset} s must be >= 0 and before the end of the run (--seconds {seconds})")
    cfg = eval_task(frames, num_envs, terrain, seconds, seed, overrides)
    # start on every row of tiles, not only the first: fewer robots walk off the grid onto its flat border
    cfg.max_init_level = cfg.terrain.num_levels - 1
    names = list(scenarios or DEFAULT_SCENARIOS)
    return cfg, names, [scenario([name], onset, cfg) for name in names]


def check_eval_options(options: object, where: str) -> dict:
    """Keyword overrides of evaluate_ate's protocol (EVAL_OPTIONS), checked as evaluate_ate checks
    them but before any checkpoint exists: on the task of a one-frame policy, the checkpoint's
    history length being known only once it is trained."""
    if not isinstance(options, dict):
        raise ConfigError(f"{where} must map evaluate_ate keywords to values; allowed: {', '.join(EVAL_OPTIONS)}")
    for key, value in options.items():
        if key not in EVAL_OPTIONS:
            raise ConfigError(f"{where}: unknown key {key!r}; allowed: {', '.join(EVAL_OPTIONS)}")
        kind, noun = EVAL_OPTIONS[key]
        if isinstance(value, bool) or not isinstance(value, kind) or (
                kind is list and not all(isinstance(item, str) for item in value)):
            raise ConfigError(f"{where}.{key}: expected {noun}, got {value!r}")
    given = TABLE_III_PROTOCOL | options
    try:
        parse_command(given["command"])
        ate_task(1, given["num_envs"], given["terrain"], given["seconds"], given["seed"], given["overrides"],
                 given["scenarios"], given["onset"])
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return options


def evaluate_ate(checkpoint: str, num_envs: int = 100, terrain: str = "fractal", command: str = "1.0,0,0",
                 seconds: float = 10.0, scenarios: list[str] | None = None, seed: int = 0,
                 json_out: str | None = None, markdown_out: str | None = None,
                 overrides: list[str] | None = None, true_inputs: str = "", onset: float = 0.0) -> dict:
    """Check every input, run each scenario, print the tables and write the files atomically.
    `onset` > 0 s has each fault set in mid-walk (the paper's protocol: 0, faulty from the start).
    `true_inputs` ("lin_vel", "fault" or both, comma-separated) feeds the policy those true values
    instead of its estimator's, which tells the estimator's share of the error from the policy's;
    the fault-estimate scores stay the estimator's."""
    json_path = check_out_path("--json", json_out, (".json",)) if json_out else None
    md_path = check_out_path("--markdown", markdown_out, (".md",)) if markdown_out else None
    ckpt = read_policy_checkpoint(checkpoint)
    truth = tuple(name.strip() for name in true_inputs.split(",") if name.strip())
    layout_policy(ckpt, truth)  # a true input the variant does not estimate fails here, before any simulation
    velocity = parse_command(command)
    cfg, names, parsed = ate_task(history_frames(ckpt), num_envs, terrain, seconds, seed, overrides, scenarios, onset)
    started = time.perf_counter()
    _, blocks = rollout_checkpoint(checkpoint, ckpt, cfg, parsed, velocity, seconds, truth)
    results = [scenario_result(name, faults, arrays) for name, faults, arrays in zip(names, parsed, blocks)]
    for r in results:
        print(f"eval ate: {r['name']}: ATE {_cell(r['ate'])} m/s, survival {r['survival']:.2f}", file=sys.stderr)
    print(f"eval ate: {len(names)} scenarios x {num_envs} robots in one env, {time.perf_counter() - started:.0f} s",
          file=sys.stderr, flush=True)
    fault_ates = [r["ate"] for r in results if r["joint"] and r["ate"] is not None]
    report = {"checkpoint": checkpoint, "variant": ckpt["variant"], "iteration": ckpt["iter"],
              "mean_ate": statistics.fmean(fault_ates) if fault_ates else None,  # over the fault scenarios
              "protocol": {"num_envs": num_envs, "terrain": terrain, "command": list(velocity), "seconds": seconds,
                           "seed": seed, "onset": onset, "overrides": list(overrides or []), "true_inputs": list(truth),
                           "fault_window": f"after the first {SETTLE_FRACTION:.0%} of the run"
                                           + (f" and the onset at {onset} s" if onset else "")},
              "scenarios": results}
    text = markdown(report)
    print(text, end="")
    if json_path:
        write_atomic(json_path, lambda f: f.write(json.dumps(report, indent=2).encode()))
    if md_path:
        write_atomic(md_path, lambda f: f.write(text.encode()))
    return report


# evaluate_ate's defaults of the options a sweep may change: the Table III protocol
TABLE_III_PROTOCOL = {name: p.default for name, p in inspect.signature(evaluate_ate).parameters.items()
                      if name in EVAL_OPTIONS}
