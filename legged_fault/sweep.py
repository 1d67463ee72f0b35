"""`legged-fault sweep experiments/NAME.yaml`: variants x seeds, trained, then measured as Table III.

The YAML holds TrainCfg overrides (`extends: cpu`: the default recipe) and a `sweep` section:
`variants`, `seeds`, `out` (the root folder) and, optional, `seeds_by_variant` (variant -> its own
seeds, for the variants that train other seeds than `seeds`) and `eval`: keyword overrides of
evaluate_ate's protocol (ate.EVAL_OPTIONS; none: the Table III protocol). Each run trains into
out/<variant>/seed_<k>, seed by seed (every variant's first seed before any second); a run that
already finished is skipped and a partial one resumed, so a killed sweep picks up where it stopped.
`eval ate` then measures each run's final checkpoint into out/<variant>/seed_<k>/ate.json, skipped
where that file measured it already. The summary (summary.md, summary.json in `out`) gives per
variant Table III's columns and means (ate.table_columns) of the ATE, the ATE while up, the survival
and, for the variants that estimate f_t, the fault F1, each as mean and 95% interval over seeds;
then the training-log metrics, a final metric being the mean of the last 10% of the logged iterations.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

import yaml

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError
from legged_fault.evaluation.ate import MEAN_COLUMNS, TABLE_COLUMNS, check_eval_options, evaluate_ate, table_columns
from legged_fault.evaluation.protocol import finite_or_none
from legged_fault.metrics import mean_ci95
from legged_fault.runners.variants import check_variant
from legged_fault.tb_logs import event_files, read_scalars
from legged_fault.train import (
    TrainCfg,
    checkpoints,
    experiment_path,
    iterations_left,
    load_experiment,
    run_folders,
    train,
)

METRICS = {
    "lin_vel_error": "Episode/lin_vel_error",  # m/s, |c_xy - v_xy| averaged over each finished episode
    "track_lin_vel": "Episode_Reward/track_lin_vel",
    "terrain_level": "Curriculum/terrain_level",
    "mean_reward": "Train/mean_reward",
    "fault_f1": "Estimator/fault_f1",
    "estimator_lin_vel_error": "Estimator/lin_vel_error",
}
# the scenario metrics of an ate.json summarised over seeds, and their names in the tables
SEED_METRICS = {"ate": "ATE (m/s)", "ate_alive": "ATE while up (m/s)", "survival": "survival",
                "fault_f1": "fault F1"}
RECORD = "sweep.json"  # in `out`: the sweep file the folder was trained from, for `legged-fault report`


def check_seeds(seeds, where: str) -> list[int]:
    if not (isinstance(seeds, list) and seeds and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
        raise ConfigError(f"{where} must be a list of integers, got {seeds!r}")
    return seeds


def final_metrics(run_dir: Path, tail: float = 0.1) -> dict[str, float]:
    """The training-log metrics of a run; none for a run folder copied in without its event files."""
    if not event_files(run_dir):
        return {}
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
    seeds = check_seeds(spec["seeds"], f"{path}: sweep.seeds")
    own = spec.get("seeds_by_variant") or {}
    if not isinstance(own, dict) or not set(own) <= set(spec["variants"]):
        raise ConfigError(f"{path}: sweep.seeds_by_variant maps some of sweep.variants ({', '.join(spec['variants'])}) "
                          f"to their seeds, got {own!r}")
    spec["runs"] = {v: check_seeds(own[v], f"{path}: sweep.seeds_by_variant.{v}") if v in own else seeds
                    for v in spec["variants"]}
    spec["eval"] = check_eval_options(spec.get("eval") or {}, "sweep.eval")
    return spec


def run_dir(out: Path, variant: str, seed: int) -> Path:
    return out / variant / f"seed_{seed}"


def run_sweep(path: str) -> Path:
    spec = load_sweep(path)
    out = Path(spec["out"])
    by_variant = spec["runs"]
    # every variant's first seed first
    runs = [(v, seeds[i]) for i in range(max(map(len, by_variant.values()))) for v, seeds in by_variant.items()
            if i < len(seeds)]
    cfgs = {(v, s): load_experiment(path, {"variant": v, "seed": s, "log_dir": str(run_dir(out, v, s))})
            for v, s in runs}  # every config checked before the first run starts
    for cfg in cfgs.values():
        check_copied_run(cfg)
    out.mkdir(parents=True, exist_ok=True)
    record = {"experiment": path, "variants": spec["variants"], "seeds": by_variant, "eval": spec["eval"]}
    write_atomic(out / RECORD, lambda f: f.write(json.dumps(record, indent=2).encode()))
    for i, ((variant, seed), cfg) in enumerate(cfgs.items()):
        left = iterations_left(cfg)
        where = f"sweep {i + 1}/{len(runs)}: {variant} seed {seed}"
        print(f"{where}: " + ("done" if left <= 0 else f"{left} iterations left"), file=sys.stderr, flush=True)
        if left > 0:
            train(cfg, resume=any(checkpoints(d) for d in run_folders(cfg)))
        measure(Path(cfg.log_dir), spec["eval"], where)
    return summarize(out, by_variant, out)


def check_copied_run(cfg: TrainCfg) -> None:
    """A run folder filled before the sweep (a run of the same recipe copied in, to be reused) must
    hold the variant and seed its place names."""
    config = Path(cfg.log_dir) / "config.yaml"
    if not config.is_file():
        return
    held = yaml.safe_load(config.read_text()) or {}
    if (held.get("variant"), held.get("seed")) != (cfg.variant, cfg.seed):
        raise ConfigError(f"{cfg.log_dir} holds a run of variant {held.get('variant')!r}, seed {held.get('seed')!r} "
                          f"(its config.yaml), not {cfg.variant!r}, seed {cfg.seed}")


def measure(folder: Path, options: dict, where: str) -> Path:
    """folder/ate.json: `eval ate` of the run's final checkpoint (kim's: the student's), with the
    Table III protocol but for `options`; an ate.json that measured that checkpoint is kept."""
    final, path = checkpoints(folder)[-1], folder / "ate.json"
    if path.is_file() and Path(json.loads(path.read_text())["checkpoint"]).name == final.name:
        print(f"{where}: {path} measured {final.name}", file=sys.stderr, flush=True)
        return path
    print(f"{where}: eval ate of {final} -> {path}", file=sys.stderr, flush=True)
    evaluate_ate(str(final), json_out=str(path), **options)
    return path


def over_seeds(reports: list[dict]) -> dict[str, dict[str, dict[str, float | None]]]:
    """Per metric of SEED_METRICS, per column of ate.table_columns: the mean and the 95% half-width
    (null for one seed) over the reports (one a seed) where it is defined. A metric no report has
    (the fault F1 of a variant that estimates no f_t) is left out."""
    table = {}
    for metric in SEED_METRICS:
        per_seed = [table_columns(report, metric) for report in reports]
        row = {}
        for column in (*TABLE_COLUMNS, *MEAN_COLUMNS):
            values = [columns[column] for columns in per_seed if columns[column] is not None]
            if values:
                mean, half = mean_ci95(values)
                row[column] = {"mean": mean, "ci95": finite_or_none(half)}
        if row:
            table[metric] = row
    return table


def read_reports(out: Path, variant: str, seeds: list[int]) -> list[dict]:
    """The ate.json of each seed's run folder, in the order of `seeds`."""
    return [json.loads((run_dir(out, variant, seed) / "ate.json").read_text()) for seed in seeds]


def variant_summary(out: Path, variant: str, seeds: list[int]) -> dict:
    """One variant's row of the summary: its seeds, the iteration each was measured at, the Table III
    metrics over seeds, and the training-log metrics over the seeds whose event files it has."""
    reports = read_reports(out, variant, seeds)
    training: dict[str, list[float]] = {}
    for seed in seeds:
        for name, value in final_metrics(run_dir(out, variant, seed)).items():
            training.setdefault(name, []).append(value)
    return {"seeds": seeds, "iterations": [r["iteration"] for r in reports], **over_seeds(reports),
            "training": {name: dict(zip(("mean", "ci95"), map(finite_or_none, mean_ci95(values))))
                         for name, values in training.items()}}


def summarize(out: Path, runs: dict[str, list[int]], dest: Path) -> Path:
    """summary.json and summary.md in `dest` from the sweep folder `out`: variant -> its seeds."""
    summary = {variant: variant_summary(out, variant, seeds) for variant, seeds in runs.items()}
    write_atomic(dest / "summary.json", lambda f: f.write(json.dumps(summary, indent=2).encode()))
    text = summary_markdown(summary)
    path = dest / "summary.md"
    write_atomic(path, lambda f: f.write(text.encode()))
    print(text)
    return path


def cell(value: dict | None, digits: int = 3) -> str:
    """A {"mean", "ci95"} of over_seeds as `mean +- half-width` (the mean alone for one seed)."""
    if value is None:
        return "-"
    return f"{value['mean']:.{digits}f}" + ("" if value["ci95"] is None else f" +- {value['ci95']:.{digits}f}")


def summary_markdown(summary: dict) -> str:
    """The tables of a summary: one per metric of SEED_METRICS (Table III's columns, then its means),
    then the training-log metrics."""
    columns = (*TABLE_COLUMNS, *MEAN_COLUMNS)
    lines = ["Each cell: mean +- 95% interval over seeds (no interval for one seed); columns as Table III's "
             "(left and right averaged), then the means over the locked, the weakened and all fault scenarios."]
    for metric, title in SEED_METRICS.items():
        rows = {v: row[metric] for v, row in summary.items() if metric in row}
        if rows:
            lines += ["", f"### {title}", "", "| variant | seeds | " + " | ".join(columns) + " |",
                      "|---" * (len(columns) + 2) + "|"]
            lines += [f"| {v} | {len(summary[v]['seeds'])} | " + " | ".join(cell(row.get(c)) for c in columns) + " |"
                      for v, row in rows.items()]
    names = [n for n in METRICS if any(n in row["training"] for row in summary.values())]
    if names:
        lines += ["", "### Training (the mean of the last 10% of the logged iterations)", "",
                  "| variant | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        lines += [f"| {v} | " + " | ".join(cell(row["training"].get(n)) for n in names) + " |"
                  for v, row in summary.items()]
    return "\n".join(lines) + "\n"
