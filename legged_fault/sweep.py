"""`legged-fault sweep experiments/NAME.yaml`: a named set of variants x seeds at one budget.

The YAML holds TrainCfg overrides (the budget: max_iterations, num_envs, ...) and a `sweep`
section: `variants`, `seeds` and `out` (the root folder). Each run trains into
out/<variant>/seed_<k>; a run that already finished is skipped and a partial one resumed, so a
killed sweep picks up where it stopped. The summary (summary.md, summary.json in `out`) gives
each final metric as mean and 95% interval over seeds; a final metric is the mean of the last
10% of the logged iterations.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

import yaml

from legged_fault.config import ConfigError
from legged_fault.metrics import mean_ci95
from legged_fault.runners.variants import check_variant
from legged_fault.tb_logs import read_scalars
from legged_fault.train import checkpoints, experiment_path, iterations_left, load_experiment, run_folders, train

METRICS = {
    "lin_vel_error": "Episode/lin_vel_error",  # m/s, |c_xy - v_xy| averaged over each finished episode
    "track_lin_vel": "Episode_Reward/track_lin_vel",
    "terrain_level": "Curriculum/terrain_level",
    "mean_reward": "Train/mean_reward",
    "fault_f1": "Estimator/fault_f1",
    "estimator_lin_vel_error": "Estimator/lin_vel_error",
}


def final_metrics(run_dir: Path, tail: float = 0.1) -> dict[str, float]:
    scalars = read_scalars(run_dir)
    out = {}
    for name, tag in METRICS.items():
        if tag in scalars:
            values = scalars[tag][1]
            out[name] = statistics.fmean(values[-max(1, int(len(values) * tail)):])
    return out


def load_sweep(path: str) -> dict:
    data = yaml.safe_load(experiment_path(path).read_text()) or {}
    spec = data.get("sweep")
    if not isinstance(spec, dict) or not spec.get("variants") or not spec.get("seeds") or not spec.get("out"):
        raise ConfigError(f"{path}: a sweep file needs a `sweep:` section with `variants`, `seeds` and `out`")
    for variant in spec["variants"]:
        check_variant(variant)
    return spec


def run_sweep(path: str) -> Path:
    spec = load_sweep(path)
    out = Path(spec["out"])
    runs = [(v, int(s)) for v in spec["variants"] for s in spec["seeds"]]
    cfgs = {(v, s): load_experiment(path, {"variant": v, "seed": s, "log_dir": str(out / v / f"seed_{s}")})
            for v, s in runs}  # every config checked before the first run starts
    for i, ((variant, seed), cfg) in enumerate(cfgs.items()):
        left = iterations_left(cfg)
        print(f"sweep {i + 1}/{len(runs)}: {variant} seed {seed}: "
              + ("done" if left <= 0 else f"{left} iterations left"), file=sys.stderr, flush=True)
        if left > 0:
            train(cfg, resume=any(checkpoints(d) for d in run_folders(cfg)))
    return summarize(out, spec["variants"], [s for _, s in runs[: len(spec["seeds"])]])


def summarize(out: Path, variants: list[str], seeds: list[int]) -> Path:
    table = {v: {name: mean_ci95(vals) for name, vals in _collect(out, v, seeds).items()} for v in variants}
    (out / "summary.json").write_text(json.dumps(
        {v: {k: {"mean": m, "ci95": c} for k, (m, c) in row.items()} for v, row in table.items()}, indent=2))
    names = [n for n in METRICS if any(n in row for row in table.values())]
    lines = [f"Final metrics over seeds {seeds} (mean +- 95% interval)", "",
             "| variant | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for v, row in table.items():
        cells = [f"{row[n][0]:.3f} +- {row[n][1]:.3f}" if n in row else "-" for n in names]
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    path = out / "summary.md"
    path.write_text("\n".join(lines) + "\n")
    print(path.read_text())
    return path


def _collect(out: Path, variant: str, seeds: list[int]) -> dict[str, list[float]]:
    values: dict[str, list[float]] = {}
    for seed in seeds:
        for name, value in final_metrics(out / variant / f"seed_{seed}").items():
            values.setdefault(name, []).append(value)
    return values
