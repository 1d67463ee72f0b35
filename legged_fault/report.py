"""`legged-fault report SWEEP_DIR --out results`: the results folder, from a folder `legged-fault sweep` filled.

In `out`, from each run's ate.json: ate_<variant>.json (every seed's report, the mean ATE over seeds
and the recipe), summary.md / summary.json (sweep.summarize's tables), curves.png (Fig. 5, one line
per variant, from the runs whose training log the sweep folder holds), transition_<variant>_<joint>_
<kind>.png / .json (Fig. 6: TRANSITIONS), <variant>/model.pt (the lowest seed's final checkpoint cut
to its policy, slim_checkpoint) with the run's config.yaml beside it, and README.md, written by
`readme` from the JSON files alone, so that it can be checked against them.
"""

from __future__ import annotations

import json
import shlex
import statistics
import sys
from pathlib import Path

import torch
import yaml

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError
from legged_fault.envs.commands import parse_command
from legged_fault.evaluation.ate import DEFAULT_SCENARIOS, MEAN_COLUMNS, TABLE_COLUMNS, TABLE_III_PROTOCOL
from legged_fault.evaluation.curves import plot_curves
from legged_fault.evaluation.protocol import finite_or_none
from legged_fault.evaluation.transition import evaluate_transition
from legged_fault.metrics import mean_ci95
from legged_fault.runners.policy_io import policy_role, read_policy_checkpoint
from legged_fault.sweep import RECORD, cell, over_seeds, read_reports, run_dir, summarize
from legged_fault.tb_logs import event_files
from legged_fault.train import checkpoints

# Table III of the paper: ATE (m/s) in Isaac Gym, 100 robots on fractal noise of 0.12 m commanded
# 1.0 m/s forward for 10 s. Per method, in the order of ate.TABLE_COLUMNS (locked then weakened,
# front then rear, hip, thigh, calf), then the paper's mean over the 24 fault scenarios.
PAPER_TABLE_III = {
    "kim": (0.3143, 0.3965, 0.4062, 0.3341, 0.3169, 0.3921,
            0.3952, 0.4052, 0.3165, 0.4599, 0.3789, 0.3356, 0.3710),
    "ftnet": (0.2634, 0.3300, 0.2701, 0.2694, 0.2988, 0.3184,
              0.2884, 0.2593, 0.2738, 0.2915, 0.2625, 0.2916, 0.2848),
    "no_fault_vector": (0.2745, 0.2981, 0.2068, 0.2488, 0.2516, 0.4070,
                        0.2750, 0.2992, 0.2078, 0.2480, 0.2510, 0.4065, 0.2812),
    "no_modulation": (0.2082, 0.2620, 0.2397, 0.2533, 0.2698, 0.2755,
                      0.2493, 0.2511, 0.2304, 0.2074, 0.2737, 0.1904, 0.2426),
    "dreamflex": (0.1581, 0.1761, 0.1587, 0.1300, 0.1539, 0.1407,
                  0.2032, 0.1783, 0.2021, 0.1832, 0.2419, 0.2172, 0.1786),
}
METHODS = {"kim": "Kim et al.", "ftnet": "FT-Net", "no_fault_vector": "DreamFLEX w/o joint fault vector",
           "no_modulation": "DreamFLEX w/o modulation", "dreamflex": "DreamFLEX", "oracle": "oracle"}
ORDER = tuple(METHODS)  # Table III's rows, then the oracle the paper draws only in Fig. 5
# Fig. 6 for the variant with f_t and the one without, on the paper's FR calf lock and on a limp RR thigh
TRANSITIONS = (("dreamflex", "no_fault_vector"), ("FR_calf:locked", "RR_thigh:weakened"))
NO_INTERVAL = "no interval (one seed)"  # a comparison's cell where a side has a single seed
FALLS = 0.9  # a survival below it reads a gap to the paper as robots falling
POLICY_KEYS = ("variant", "train_cfg", "obs_layout", "iter", "phase", "format")  # and the acting network's weights


def paper_columns(variant: str) -> dict[str, float]:
    """The paper's Table III row of `variant` in ate.table_columns' layout; its locked and weakened
    means (the paper prints neither) are the means of its six columns each."""
    values = dict(zip((*TABLE_COLUMNS, "mean"), PAPER_TABLE_III[variant], strict=True))
    half = len(TABLE_COLUMNS) // 2
    values["locked mean"] = statistics.fmean(values[c] for c in TABLE_COLUMNS[:half])
    values["weakened mean"] = statistics.fmean(values[c] for c in TABLE_COLUMNS[half:])
    return values


def slim_checkpoint(ckpt: dict) -> dict:
    """A training checkpoint cut to what loads its policy (policy_io): the acting network's weights
    (the actor's, a kim student's) and their description; the critic, the optimizer states and the
    curricula's state go."""
    weights = f"{policy_role(ckpt)}_state_dict"
    return {key: ckpt[key] for key in POLICY_KEYS if key in ckpt} | {weights: ckpt[weights]}


def read_record(folder: Path) -> dict:
    path = folder / RECORD
    if not path.is_file():
        raise ConfigError(f"{folder} holds no {RECORD}: not a folder of `legged-fault sweep` (its `sweep.out`)")
    return json.loads(path.read_text())


def planned_runs(record: dict) -> dict[str, list[int]]:
    """variant -> the seeds the sweep file names for it, lowest first (one list for all in older records)."""
    seeds = record["seeds"]
    return {v: sorted(seeds[v] if isinstance(seeds, dict) else seeds) for v in record["variants"]}


def evaluated_runs(folder: Path, record: dict) -> dict[str, list[int]]:
    """variant -> its seeds whose ate.json measured the run's final checkpoint, lowest first, the
    variants in the sweep's order; a run measured before it trained on is one error line, a variant
    with no measured run a note."""
    runs: dict[str, list[int]] = {}
    for variant, seeds in planned_runs(record).items():
        for seed in seeds:
            run = run_dir(folder, variant, seed)
            if not (run / "ate.json").is_file():
                continue
            measured = Path(json.loads((run / "ate.json").read_text())["checkpoint"]).name
            found = checkpoints(run)
            if not found or found[-1].name != measured or not (run / "config.yaml").is_file():
                raise ConfigError(f"{run}/ate.json measured {measured}, not the run's final checkpoint "
                                  f"({found[-1].name if found else 'none'}) beside its config.yaml: "
                                  "run the sweep again to measure it")
            runs.setdefault(variant, []).append(seed)
        if variant not in runs:
            print(f"report: {variant}: no run of {folder}/{variant} measured yet, left out", file=sys.stderr)
    if not runs:
        raise ConfigError(f"no run in {folder} has its ate.json yet: run `legged-fault sweep` first")
    return runs


def logged_seeds(folder: Path, variant: str, seeds: list[int]) -> list[int]:
    """The seeds whose run folder holds its training log (a run copied in may have lost it)."""
    return [seed for seed in seeds if event_files(run_dir(folder, variant, seed))]


def variant_results(folder: Path, record: dict, out: str, variant: str, seeds: list[int]) -> dict:
    """ate_<variant>.json: the mean ATE over seeds, the recipe, the seeds the learning curves draw
    (those with a training log), and every seed's ate.json."""
    reports = read_reports(folder, variant, seeds)
    means = [r["mean_ate"] for r in reports if r["mean_ate"] is not None]
    mean, half = mean_ci95(means) if means else (None, None)
    config = yaml.safe_load((run_dir(folder, variant, seeds[0]) / "config.yaml").read_text())
    recipe = {"experiment": record["experiment"], "sweep": str(folder), "results": out,
              "num_envs": config["task"]["sim"]["num_envs"], "max_iterations": config["max_iterations"],
              "device": config["device"], "planned": planned_runs(record)}
    return {"variant": variant, "mean_ate": mean, "mean_ate_ci95": finite_or_none(half), "recipe": recipe,
            "logged_seeds": logged_seeds(folder, variant, seeds),
            "seeds": [{"seed": seed, **report} for seed, report in zip(seeds, reports)]}


def _write(path: Path, data: bytes) -> None:
    write_atomic(path, lambda f: f.write(data))


def transition_name(variant: str, fault: str) -> str:
    return f"transition_{variant}_{fault.replace(':', '_')}"


def write_report(sweep: str, out: str) -> Path:
    """Every file of the results folder `out` from the sweep folder `sweep`; returns its README."""
    folder, dest = Path(sweep), Path(out)
    record = read_record(folder)
    if not dest.parent.resolve().is_dir():
        raise ConfigError(f"--out {out!r}: folder {str(dest.parent)!r} does not exist")
    runs = evaluated_runs(folder, record)
    finals = {v: checkpoints(run_dir(folder, v, seeds[0]))[-1] for v, seeds in runs.items()}
    dest.mkdir(exist_ok=True)
    for variant, seeds in runs.items():
        results = variant_results(folder, record, out, variant, seeds)
        _write(dest / f"ate_{variant}.json", json.dumps(results, indent=2).encode())
        (dest / variant).mkdir(exist_ok=True)
        ckpt = read_policy_checkpoint(str(finals[variant]))
        write_atomic(dest / variant / "model.pt", lambda f, c=ckpt: torch.save(slim_checkpoint(c), f))
        _write(dest / variant / "config.yaml", (finals[variant].parent / "config.yaml").read_bytes())
        print(f"report: {variant}: {len(seeds)} seeds, {finals[variant]} -> {dest / variant / 'model.pt'}",
              file=sys.stderr, flush=True)
    summarize(folder, runs, dest)
    logged = [run_dir(folder, v, s) for v, seeds in runs.items() for s in logged_seeds(folder, v, seeds)]
    for run in (run_dir(folder, v, s) for v, seeds in runs.items() for s in seeds):
        if run not in logged:
            print(f"report: {run} holds no training log: in the tables, not in curves.png", file=sys.stderr)
    if logged:
        plot_curves(list(map(str, logged)), str(dest / "curves.png"), by_variant=True)
    else:  # no figure, rather than an earlier report's
        (dest / "curves.png").unlink(missing_ok=True)
    for variant in (v for v in TRANSITIONS[0] if v in runs):
        for fault in TRANSITIONS[1]:
            name = transition_name(variant, fault)
            evaluate_transition(str(finals[variant]), str(dest / f"{name}.png"), json_out=str(dest / f"{name}.json"),
                                fault=fault)
    path = dest / "README.md"
    _write(path, readme(dest).encode())
    print(f"report: {len(runs)} variants -> {path}", file=sys.stderr, flush=True)
    return path


def load_results(results: Path) -> tuple[dict[str, dict], list[dict]]:
    """The ate_<variant>.json files of a results folder in ORDER, and its transition JSON files."""
    ates = {data["variant"]: data for data in (json.loads(p.read_text()) for p in results.glob("ate_*.json"))}
    transitions = [json.loads(p.read_text()) for p in sorted(results.glob("transition_*.json"))]
    return {v: ates[v] for v in sorted(ates, key=ORDER.index)}, transitions


def readme(results: Path) -> str:
    """results/README.md from the folder's JSON files alone."""
    ates, transitions = load_results(results)
    if not ates:
        raise ConfigError(f"{results} holds no ate_<variant>.json: write it with `legged-fault report`")
    tables = {v: over_seeds(data["seeds"]) for v, data in ates.items()}
    recipe = next(iter(ates.values()))["recipe"]
    lines = [
        "# Results: the paper's comparison on one recipe", "",
        f"Written by `legged-fault report {recipe['sweep']} --out {recipe['results']}` from the JSON files "
        "beside it (`ate_<variant>.json`: every seed's `eval ate` report; `transition_*.json`); "
        "`tests/test_results.py` checks that it matches them.", "",
        *_setup(ates), "", *_table_iii(ates, tables), "", *_ordering(ates, tables), "",
        *_differences(ates, tables), "", *_fault_scores(ates, tables), "", *_figures(ates, transitions), "",
        *_commands(ates, transitions),
    ]
    return "\n".join(lines) + "\n"


def _setup(ates: dict[str, dict]) -> list[str]:
    lines = ["Each variant was trained in MuJoCo with the sweep's recipe:"]
    for variant, data in ates.items():
        r, seeds = data["recipe"], data["seeds"]
        per_phase = " per phase (teacher, then student)" if variant == "kim" else ""
        iterations = [str(s["iteration"]) for s in seeds]
        if len(set(iterations)) == 1:  # one number for all seeds, as their budget is one
            iterations = iterations[:1]
        lines.append(f"- `{variant}`: `{r['experiment']}`, {r['num_envs']} envs, {r['max_iterations']} iterations"
                     f"{per_phase} on {r['device']}; {_seed_list([s['seed'] for s in seeds])}, measured at "
                     f"iteration {', '.join(iterations)}")
    lines += _pending(ates)
    protocols = {v: _protocol(data["seeds"][0]) for v, data in ates.items()}
    if len(set(protocols.values())) == 1:
        lines += ["", f"Every seed's final checkpoint was measured with {next(iter(protocols.values()))}."]
    else:
        lines += ["", "Each seed's final checkpoint was measured with"]
        lines += [f"- `{variant}`: {text}" for variant, text in protocols.items()]
    return lines + ["", "ATE in m/s. Ours: the mean over seeds +- its 95% interval (Student t over the seeds; none "
                    "for one seed) of each seed's value, itself the mean over the robots of the column's scenarios "
                    "(left and right joints averaged, as the paper's columns are)."]


def _pending(ates: dict[str, dict]) -> list[str]:
    """The runs the sweep file plans that no seed here measured yet, so that a partial table says so."""
    recipe = next(iter(ates.values()))["recipe"]
    if "planned" not in recipe:  # written by an older version
        return []
    measured = {v: {s["seed"] for s in data["seeds"]} for v, data in ates.items()}
    pending = {v: [s for s in seeds if s not in measured.get(v, ())] for v, seeds in recipe["planned"].items()}
    pending = {v: seeds for v, seeds in pending.items() if seeds}
    if not pending:
        return ["", f"These are all the runs `{recipe['experiment']}` plans."]
    runs = "; ".join(f"`{v}` {_seed_list(s)}" for v, s in pending.items())
    return ["", f"`{recipe['experiment']}` also plans runs not measured yet, which every table here leaves out: "
                f"{runs}."]


def _seed_list(seeds: list[int]) -> str:
    return f"seed{'s' * (len(seeds) > 1)} {', '.join(map(str, seeds))}"


def _protocol(report: dict) -> str:
    p, names = report["protocol"], [s["name"] for s in report["scenarios"]]
    text = (f"`eval ate`: {p['num_envs']} robots per scenario on the {p['terrain']} terrain, commanded "
            f"{_vector(p['command'])} for {p['seconds']:g} s, {len(names)} scenarios")
    differences = _protocol_differences(report)
    return text + (f" (not Table III's protocol: {'; '.join(differences)})" if differences else " (Table III's)")


def _protocol_differences(report: dict) -> list[str]:
    p, names = report["protocol"], [s["name"] for s in report["scenarios"]]
    out = [f"{key} {p[key]!r}, not {TABLE_III_PROTOCOL[key]!r}" for key in ("num_envs", "terrain", "seconds")
           if p[key] != TABLE_III_PROTOCOL[key]]
    if tuple(p["command"]) != parse_command(TABLE_III_PROTOCOL["command"]):
        out.append(f"command {_vector(p['command'])}")
    if names != list(DEFAULT_SCENARIOS):
        out.append(f"scenarios {', '.join(names)}")
    out += [f"--set {pair}" for pair in p.get("overrides", [])]
    if p["true_inputs"]:
        out.append(f"the true {', '.join(p['true_inputs'])} fed to the policy")
    return out


def _vector(values: list[float]) -> str:
    return ",".join(f"{v:g}" for v in values)


def _table_iii(ates: dict[str, dict], tables: dict[str, dict]) -> list[str]:
    columns = (*TABLE_COLUMNS, *MEAN_COLUMNS)
    lines = ["## Table III, line by line", "",
             "Each method's row in the paper (Isaac Gym), then ours. The paper prints no locked and weakened "
             "means: those in its rows are the means of its six columns.", "",
             "| method | | seeds | " + " | ".join(columns) + " |", "|---" * (len(columns) + 3) + "|"]
    for variant, data in ates.items():
        name = f"{METHODS[variant]} (`{variant}`)"
        if variant in PAPER_TABLE_III:
            paper = paper_columns(variant)
            lines.append(f"| {name} | paper | | " + " | ".join(f"{paper[c]:.4f}" for c in columns) + " |")
            name = ""
        ate = tables[variant]["ate"]
        lines.append(f"| {name} | ours | {len(data['seeds'])} | " + " | ".join(cell(ate.get(c)) for c in columns)
                     + " |")
    if "oracle" in ates:
        lines += ["", "The oracle (the policy fed the privileged state) has no row in Table III; the paper draws "
                  "it in Fig. 5 only."]
    return lines


def _ranked(variants: list[str], values: dict[str, float]) -> str:
    return " < ".join(f"`{v}` {values[v]:.3f}" for v in sorted(variants, key=values.__getitem__))


def _ordering(ates: dict[str, dict], tables: dict[str, dict]) -> list[str]:
    paper_order = sorted((v for v in PAPER_TABLE_III if v in ates), key=lambda v: PAPER_TABLE_III[v][-1])
    ours = {v: tables[v]["ate"]["mean"]["mean"] for v in ates if "mean" in tables[v]["ate"]}
    rows = []
    for better, worse in zip(paper_order, paper_order[1:]):
        pair = f"{METHODS[better]} vs {METHODS[worse]}"
        for column in MEAN_COLUMNS:
            a, b = paper_columns(better)[column], paper_columns(worse)[column]
            x, y = tables[better]["ate"].get(column), tables[worse]["ate"].get(column)
            if x is None or y is None:
                continue
            order = "holds" if (x["mean"] < y["mean"]) == (a < b) else "reversed"
            if x["ci95"] is None or y["ci95"] is None:
                overlap = NO_INTERVAL
            else:
                overlap = "overlap" if abs(x["mean"] - y["mean"]) <= x["ci95"] + y["ci95"] else "apart"
            rows.append((f"| {pair} | {column} | {a:.4f} {'<' if a < b else '>'} {b:.4f} | {cell(x)} vs {cell(y)} "
                         f"| {order} | {overlap} |", order, overlap))
            pair = ""
    holding, overlapping = sum(r[1] == "holds" for r in rows), sum(r[2] == "overlap" for r in rows)
    both = sum(r[2] != NO_INTERVAL for r in rows)
    intervals = (f"where both sides have an interval ({both} of {len(rows)}), they overlap in {overlapping}"
                 if both else "no comparison has an interval on both sides yet (one seed has none)")
    return ["## The ordering", "",
            "The paper's mean ATE orders the methods "
            f"{_ranked(list(PAPER_TABLE_III), {v: PAPER_TABLE_III[v][-1] for v in PAPER_TABLE_III})}; ours "
            f"{_ranked(list(ours), ours)}.", "",
            "Each pair of methods next to each other in the paper's order (the paper's better first), over all "
            "fault scenarios and over each half: whether our means keep the paper's order, and whether our "
            f"intervals over seeds overlap. The order holds in {holding} of {len(rows)}; {intervals}.", "",
            "| pair | over | paper | ours | order | intervals |", "|---|---|---|---|---|---|", *(r[0] for r in rows)]


def _reading(ours: dict, paper: float, survival: dict | None, alive: dict | None) -> str:
    """Why ours differs from the paper's value, as the survival and the ATE while up tell it."""
    if ours["ci95"] is not None and abs(ours["mean"] - paper) <= ours["ci95"]:
        return "the paper's value lies within our interval"
    if ours["mean"] < paper:
        return "below the paper's"
    up = "" if alive is None else f"; while up, their ATE is {alive['mean']:.3f}"
    if survival is not None and survival["mean"] < FALLS:
        return f"robots fall: {survival['mean']:.0%} stay up, and a fall counts \\|c\\| from then on{up}"
    share = "" if survival is None else f" ({survival['mean']:.0%})"
    return f"the robots stay up{share} but track the command worse{up}"


def _differences(ates: dict[str, dict], tables: dict[str, dict]) -> list[str]:
    lines = ["## Where ours differs from the paper, and why", "",
             "| method | over | paper | ours | ours - paper | survival | ATE while up | reading |",
             "|---|---|---|---|---|---|---|---|"]
    for variant in (v for v in ates if v in PAPER_TABLE_III):
        name, paper, table = METHODS[variant], paper_columns(variant), tables[variant]
        for column in MEAN_COLUMNS:
            ours = table["ate"].get(column)
            if ours is None:
                continue
            survival, alive = table["survival"].get(column), table.get("ate_alive", {}).get(column)
            gap = ours["mean"] - paper[column]
            lines.append(f"| {name} | {column} | {paper[column]:.4f} | {cell(ours)} | {gap:+.3f} | {cell(survival, 2)} "
                         f"| {cell(alive)} | {_reading(ours, paper[column], survival, alive)} |")
            name = ""
    r = next(iter(ates.values()))["recipe"]
    lines += ["", "What else differs between the two tables:",
              "- the simulator: the paper trained and measured in Isaac Gym, ours run in MuJoCo (its own contact "
              "model and Go1 model);",
              f"- the budget: the paper trained 4,096 robots for about two hours on an NVIDIA A5000; ours trained "
              f"{r['num_envs']} for {r['max_iterations']} iterations (device {r['device']});",
              "- the baselines: ours learn from our reward set (legged_fault/runners/variants.py), the paper "
              "trained Kim et al. and FT-Net with the rewards their papers published;",
              "- the ATE: the paper defines it by name only; ours counts \\|c\\| from a fall on, and the paper's 100 "
              "robots start from one position, ours from spread spawn spots (docs/evaluation.md);"]
    off = sorted({d for data in ates.values() for s in data["seeds"] for d in _protocol_differences(s)})
    if off:
        lines.append(f"- the protocol: these reports were measured otherwise than Table III: {'; '.join(off)};")
    lines.append("- the limp motors (k_tau = 0) and what was tried on them: docs/lab_notebook/limp_motors.md.")
    return lines


def _fault_scores(ates: dict[str, dict], tables: dict[str, dict]) -> list[str]:
    rows = {v: t["fault_f1"] for v, t in tables.items() if "fault_f1" in t}
    lines = ["## Fault estimation", ""]
    if not rows:
        return lines + ["No variant here estimates the fault vector."]
    lines += ["The F1 of the estimated f_t over the last 90% of each run while the robot is up (the paper gives "
              "none); the other variants estimate no fault vector.", "",
              "| method | seeds | " + " | ".join(MEAN_COLUMNS) + " |", "|---" * (len(MEAN_COLUMNS) + 2) + "|"]
    lines += [f"| {METHODS[v]} | {len(ates[v]['seeds'])} | " + " | ".join(cell(row.get(c)) for c in MEAN_COLUMNS)
              + " |" for v, row in rows.items()]
    return lines


def _figures(ates: dict[str, dict], transitions: list[dict]) -> list[str]:
    seeds = {v: [s["seed"] for s in data["seeds"]] for v, data in ates.items()}
    # files written before the report recorded logged_seeds drew every seed
    undrawn = {v: [s for s in seeds[v] if s not in data.get("logged_seeds", seeds[v])] for v, data in ates.items()}
    lines = ["## Figures", ""]
    if any(len(undrawn[v]) < len(seeds[v]) for v in ates):
        lines += ["Fig. 5, the learning curves: one line per variant, the mean over its seeds, in the band from its "
                  "lowest seed to its highest (the tables give the 95% intervals).", "",
                  "![learning curves](curves.png)"]
    if any(undrawn.values()):
        if len(lines) > 2:
            lines.append("")
        lines.append("Runs without a training log in the sweep folder, in the tables but not in the curves: "
                     + "; ".join(f"`{v}` seed{'s' * (len(s) > 1)} {', '.join(map(str, s))}"
                                 for v, s in undrawn.items() if s) + ".")
    if not transitions:
        return lines
    lines += ["", "Fig. 6, a joint failing in mid-walk (one robot on flat ground; the paper's was in Gazebo):", "",
              "| method | fault | onset (s) | detection latency (s) | tracking error before (m/s) | after (m/s) "
              "| fell at (s) |", "|---|---|---|---|---|---|---|"]
    for t in transitions:
        latency = t["detection_latency"]
        latency = ("never" if t["estimates_fault"] else "no f_t") if latency is None else f"{latency:.3f}"
        values = [t["tracking_error_before"], t["tracking_error_after"], t["fell_at"]]
        lines.append(f"| {METHODS[t['variant']]} | {t['fault']} | {t['onset']:g} | {latency} | "
                     + " | ".join("-" if v is None else f"{v:.3f}" for v in values) + " |")
    for t in transitions:
        lines += ["", f"![{t['variant']}, {t['fault']}]({transition_name(t['variant'], t['fault'])}.png)"]
    return lines


def _commands(ates: dict[str, dict], transitions: list[dict]) -> list[str]:
    r = next(iter(ates.values()))["recipe"]
    sweep, results = r["sweep"], r["results"]
    trains, evals = [], []
    for variant, data in ates.items():
        for s in data["seeds"]:
            folder = f"{sweep}/{variant}/seed_{s['seed']}"
            trains.append(shlex.join(["legged-fault", "train", "--experiment", data["recipe"]["experiment"],
                                      "--variant", variant, "--seed", str(s["seed"]), "--log-dir", folder]))
            evals.append(_ate_command(s, folder))
    shows = [shlex.join(["legged-fault", "eval", "transition", "--checkpoint", t["checkpoint"], "--fault", t["fault"],
                         "--onset", f"{t['onset']:g}", "--seconds", f"{t['seconds']:g}", "--command",
                         _vector(t["command"]), "--seed", str(t["seed"]),
                         "--out", f"{results}/{transition_name(t['variant'], t['fault'])}.png",
                         "--json", f"{results}/{transition_name(t['variant'], t['fault'])}.json"])
             for t in transitions]
    return ["## Reproduce", "",
            "Every run, its measurement and the sweep's summary (a finished run is not trained again, a killed "
            "sweep resumes):", "", "```", f"legged-fault sweep {r['experiment']}", "```", "",
            "which trains each run as", "", "```", *trains, "```", "",
            "and measures its final checkpoint (each `ate.json` is a seed of `ate_<variant>.json`) as", "",
            "```", *evals, "```", "",
            "Then this folder: the JSON files, the tables, the figures, the checkpoints and this page:", "",
            "```", f"legged-fault report {sweep} --out {results}", "```",
            *(["", "whose Fig. 6 runs are", "", "```", *shows, "```"] if shows else [])]


def _ate_command(report: dict, folder: str) -> str:
    """The run's measurement, in the sweep folder as it stands (the report names where the run was measured)."""
    p = report["protocol"]
    checkpoint = f"{folder}/{Path(report['checkpoint']).name}"
    args = ["legged-fault", "eval", "ate", "--checkpoint", checkpoint, "--num-envs", str(p["num_envs"]),
            "--terrain", p["terrain"], "--command", _vector(p["command"]), "--seconds", f"{p['seconds']:g}",
            "--seed", str(p["seed"])]
    names = [s["name"] for s in report["scenarios"]]
    if names != list(DEFAULT_SCENARIOS):
        args += [a for name in names for a in ("--scenario", name)]
    args += [a for pair in p.get("overrides", []) for a in ("--set", pair)]
    if p["true_inputs"]:
        args += ["--true-inputs", ",".join(p["true_inputs"])]
    return shlex.join([*args, "--json", f"{folder}/ate.json"])
