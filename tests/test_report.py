"""The results folder's numbers and README on synthetic reports: Table III's columns, the means over
seeds, the paper's row, the ordering and its intervals, the reading of each gap, the commands."""

import json
import shlex
import statistics

import pytest
import torch

from legged_fault import cli
from legged_fault.evaluation.ate import DEFAULT_SCENARIOS, MEAN_COLUMNS, TABLE_COLUMNS, table_columns
from legged_fault.metrics import mean_ci95
from legged_fault.report import PAPER_TABLE_III, POLICY_KEYS, paper_columns, readme, slim_checkpoint
from legged_fault.sweep import over_seeds

PROTOCOL = {"num_envs": 100, "terrain": "fractal", "command": [1.0, 0.0, 0.0], "seconds": 10.0, "seed": 0,
            "overrides": [], "true_inputs": [], "fault_window": "after the first 10% of the run"}


def report(variant, seed, locked, weakened, survival=(1.0, 1.0), alive=(None, None), f1=None):
    """An ate.json of the Table III protocol: every locked joint at ATE `locked`, every weakened one at
    `weakened` (each + 0.01 per seed), with their survival and ATE while up (default: the ATE)."""
    scenarios = []
    for name in DEFAULT_SCENARIOS:
        joint, _, kind = name.partition(":")
        k = ("locked", "weakened").index(kind) if kind else None
        ate = 0.05 if k is None else (locked, weakened)[k] + 0.01 * seed
        up = ate if k is None or alive[k] is None else alive[k]
        scenarios.append({"name": name, "joint": joint if kind else None, "kind": kind or "none", "ate": ate,
                          "ate_alive": up, "survival": 1.0 if k is None else survival[k],
                          "fault_f1": None if k is None else f1})
    fault = [s["ate"] for s in scenarios if s["joint"]]
    return {"checkpoint": f"runs/ablation/{variant}/seed_{seed}/model_849.pt", "variant": variant,
            "iteration": 849, "mean_ate": statistics.fmean(fault), "protocol": PROTOCOL, "scenarios": scenarios}


def write_results(folder, runs, planned=None):
    """ate_<variant>.json as `legged-fault report` writes them: variant -> its seeds' reports, with the
    sweep's plan (variant -> its seeds; default: the runs given)."""
    planned = planned or {variant: list(range(len(reports))) for variant, reports in runs.items()}
    for variant, reports in runs.items():
        means = [r["mean_ate"] for r in reports]
        mean, half = mean_ci95(means)
        data = {"variant": variant, "mean_ate": mean, "mean_ate_ci95": None if len(means) < 2 else half,
                "recipe": {"experiment": "experiments/ablation.yaml", "sweep": "runs/ablation", "results": "results",
                           "num_envs": 1024, "max_iterations": 850, "device": "cpu", "planned": planned},
                "seeds": [{"seed": s, **r} for s, r in enumerate(reports)]}
        (folder / f"ate_{variant}.json").write_text(json.dumps(data))


@pytest.fixture
def results(tmp_path):
    write_results(tmp_path, {
        # over seeds 0-2 (+- 0.025): locked 0.15 (the paper's 0.153), limp 0.63 with 40% up, 0.39 in all
        "dreamflex": [report("dreamflex", s, 0.14, 0.62, survival=(1.0, 0.4), alive=(None, 0.2), f1=0.9)
                      for s in range(3)],
        # locked 0.18 (below the paper's 0.251), limp 0.57 all up, 0.375 in all
        "no_modulation": [report("no_modulation", s, 0.17, 0.56, f1=0.8) for s in range(3)],
        "ftnet": [report("ftnet", s, 0.80, 0.80, f1=0.7) for s in range(2)],  # 0.805 +- 0.064
        "kim": [report("kim", 0, 0.50, 0.50)],
        "oracle": [report("oracle", 0, 0.10, 0.10)],
    })
    transition = {"checkpoint": "runs/ablation/dreamflex/seed_0/model_849.pt", "variant": "dreamflex",
                  "fault": "RR_thigh:weakened", "onset": 3.0, "seconds": 8.0, "command": [0.7, 0.0, 0.0], "seed": 0,
                  "fell_at": 4.5, "estimates_fault": True, "detection_latency": 0.12, "tracking_error_before": 0.1,
                  "tracking_error_after": 0.4}
    (tmp_path / "transition_dreamflex_RR_thigh_weakened.json").write_text(json.dumps(transition))
    blind = transition | {"checkpoint": "runs/ablation/no_fault_vector/seed_0/model_849.pt",
                          "variant": "no_fault_vector", "estimates_fault": False, "detection_latency": None}
    (tmp_path / "transition_no_fault_vector_RR_thigh_weakened.json").write_text(json.dumps(blind))
    return tmp_path


def rows(text, start):
    """The table rows of `text` from the one that starts with `start` to the next with a name."""
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(start))
    return [lines[i]] + [line for line in lines[i + 1:i + 3] if line.startswith("|  |")]


def test_the_papers_row_reproduces_its_printed_means():
    for variant, values in PAPER_TABLE_III.items():
        assert statistics.fmean(values[:12]) == pytest.approx(values[12], abs=5e-4), variant
    assert round(paper_columns("dreamflex")["locked mean"], 3) == 0.153
    assert paper_columns("no_modulation")["locked mean"] == pytest.approx(0.2514, abs=1e-4)
    assert paper_columns("kim")["locked rear calf"] == 0.3921 and paper_columns("kim")["weakened front hip"] == 0.3952


def test_table_columns_average_left_and_right_and_each_half():
    r = report("dreamflex", 0, 0.2, 0.6)
    fl, fr = (next(s for s in r["scenarios"] if s["name"] == f"{leg}_thigh:locked") for leg in ("FL", "FR"))
    fl["ate"], fr["ate"] = 0.1, 0.5
    columns = table_columns(r)
    assert list(columns) == [*TABLE_COLUMNS, *MEAN_COLUMNS]
    assert columns["locked front thigh"] == pytest.approx(0.3) and columns["locked rear thigh"] == pytest.approx(0.2)
    assert columns["locked mean"] == pytest.approx((10 * 0.2 + 0.6) / 12)
    assert columns["weakened mean"] == pytest.approx(0.6)
    assert columns["mean"] == pytest.approx((10 * 0.2 + 0.6 + 12 * 0.6) / 24)
    assert set(table_columns(r, "fault_f1").values()) == {None}  # no estimate: no value, not 0
    r["scenarios"] = [s for s in r["scenarios"] if s["name"] != "RR_calf:weakened"]
    assert table_columns(r)["weakened rear calf"] is None and table_columns(r)["weakened mean"] == pytest.approx(0.6)


def test_over_seeds_gives_mean_and_interval_and_leaves_out_what_no_seed_has():
    table = over_seeds([report("ftnet", s, 0.3, 0.5) for s in range(3)])
    mean, half = mean_ci95([0.3, 0.31, 0.32])
    assert table["ate"]["locked rear hip"] == pytest.approx({"mean": mean, "ci95": half})
    assert table["survival"]["mean"] == {"mean": 1.0, "ci95": 0.0}
    assert "fault_f1" not in table
    assert over_seeds([report("kim", 0, 0.3, 0.5)])["ate"]["mean"] == {"mean": pytest.approx(0.4), "ci95": None}


def test_readme_compares_each_line_with_the_paper(results):
    text = readme(results)
    assert text == readme(results)  # the same JSONs, the same page
    paper, ours = rows(text, "| DreamFLEX (`dreamflex`) | paper |")[:2]
    assert paper.startswith("| DreamFLEX (`dreamflex`) | paper | | 0.1581 | 0.1761 | 0.1587 | 0.1300 |")
    assert paper.endswith("| 0.1529 | 0.2043 | 0.1786 |")
    assert ours.startswith("|  | ours | 3 | 0.150 +- 0.025 |") and ours.endswith("| 0.390 +- 0.025 |")
    oracle = next(line for line in text.splitlines() if line.startswith("| oracle (`oracle`)"))
    assert oracle.startswith("| oracle (`oracle`) | ours | 1 | 0.100 |")  # no paper row, no interval
    assert "Every seed's final checkpoint was measured with `eval ate`: 100 robots" in text
    # each variant's recipe line, its seeds and the iteration they were measured at
    assert "- `dreamflex`: `experiments/ablation.yaml`, 1024 envs, 850 iterations on cpu; seeds 0, 1, 2, measured " \
           "at iteration 849\n" in text
    assert "- `oracle`: `experiments/ablation.yaml`, 1024 envs, 850 iterations on cpu; seed 0, measured at " \
           "iteration 849\n" in text
    assert "(Table III's)" in text and "not Table III's protocol" not in text


def test_readme_says_where_the_ordering_holds_and_where_the_intervals_overlap(results):
    text = readme(results)
    assert ("ours `oracle` 0.100 < `no_modulation` 0.375 < `dreamflex` 0.390 < `kim` 0.500 < `ftnet` 0.805."
            in text)
    pair = rows(text, "| DreamFLEX vs DreamFLEX w/o modulation |")
    assert pair[0].endswith("| locked mean | 0.1529 < 0.2514 | 0.150 +- 0.025 vs 0.180 +- 0.025 | holds | overlap |")
    assert pair[1].endswith("| weakened mean | 0.2043 < 0.2337 | 0.630 +- 0.025 vs 0.570 +- 0.025 | reversed | apart |")
    assert pair[2].endswith("| mean | 0.1786 < 0.2426 | 0.390 +- 0.025 vs 0.375 +- 0.025 | reversed | overlap |")
    assert rows(text, "| DreamFLEX w/o modulation vs FT-Net |")[2].endswith("| holds | apart |")
    assert rows(text, "| FT-Net vs Kim et al. |")[2].endswith("| reversed | no interval (one seed) |")
    assert "The order holds in 4 of 9; where both sides have an interval (6 of 9), they overlap in 2." in text


def test_readme_names_the_planned_runs_it_has_no_measurement_of_yet(results, tmp_path_factory):
    assert "These are all the runs `experiments/ablation.yaml` plans." in readme(results)
    partial = tmp_path_factory.mktemp("partial")
    write_results(partial, {"dreamflex": [report("dreamflex", 0, 0.14, 0.62)], "kim": [report("kim", 0, 0.5, 0.5)]},
                  planned={"dreamflex": [0, 1, 2], "no_fault_vector": [0, 1, 2], "kim": [0]})
    text = readme(partial)
    assert ("`experiments/ablation.yaml` also plans runs not measured yet, which every table here leaves out: "
            "`dreamflex` seeds 1, 2; `no_fault_vector` seeds 0, 1, 2.") in text
    assert "no comparison has an interval on both sides yet (one seed has none)." in text


def test_readme_reads_each_gap_by_survival_and_the_error_while_up(results):
    text = readme(results)
    dreamflex = rows(text, "| DreamFLEX | locked mean | 0.1529 |")
    assert dreamflex[0].endswith("| the paper's value lies within our interval |")
    assert dreamflex[1].endswith("| robots fall: 40% stay up, and a fall counts \\|c\\| from then on; while up, "
                                 "their ATE is 0.200 |")
    no_modulation = rows(text, "| DreamFLEX w/o modulation | locked mean |")
    assert no_modulation[0].endswith("| below the paper's |")
    assert no_modulation[1].endswith("| the robots stay up (100%) but track the command worse; while up, "
                                     "their ATE is 0.570 |")
    assert "| FT-Net | 2 | 0.700 +- 0.000 |" in text and "| Kim et al. | 1 |" not in text  # kim estimates no f_t


def test_readme_commands_are_the_clis(results):
    text = readme(results)
    commands = [line for line in text.splitlines() if line.startswith("legged-fault ")]
    assert ("legged-fault eval ate --checkpoint runs/ablation/dreamflex/seed_2/model_849.pt --num-envs 100 "
            "--terrain fractal --command 1,0,0 --seconds 10 --seed 0 --json runs/ablation/dreamflex/seed_2/ate.json"
            in commands)
    assert ("legged-fault train --experiment experiments/ablation.yaml --variant kim --seed 0 "
            "--log-dir runs/ablation/kim/seed_0" in commands)
    assert {"legged-fault sweep experiments/ablation.yaml", "legged-fault report runs/ablation --out results"} <= {
        *commands}
    assert len(commands) == 2 + 2 * 10 + 2  # sweep, report, train and eval ate per seed, two transitions
    parser = cli.build_parser()
    for command in commands:
        parser.parse_args(shlex.split(command)[1:])  # exits on an unknown option
    assert "| DreamFLEX | RR_thigh:weakened | 3 | 0.120 | 0.100 | 0.400 | 4.500 |" in text
    assert "| DreamFLEX w/o joint fault vector | RR_thigh:weakened | 3 | no f_t | 0.100 | 0.400 | 4.500 |" in text
    assert "![dreamflex, RR_thigh:weakened](transition_dreamflex_RR_thigh_weakened.png)" in text


def test_slim_checkpoint_keeps_the_acting_network_alone():
    weights = {name: {"w": torch.ones(2)} for name in ("actor", "critic", "student", "teacher", "optimizer")}
    described = {"variant": "kim", "train_cfg": {}, "obs_layout": {"policy": 45}, "iter": 849, "format": 2,
                 "infos": None, "env_state": {"steps": 1}}
    student = described | {"phase": "student"} | {f"{k}_state_dict": v for k, v in weights.items()}
    assert set(slim_checkpoint(student)) == {*POLICY_KEYS, "student_state_dict"}
    actor = described | {"variant": "dreamflex", "actor_state_dict": weights["actor"],
                         "critic_state_dict": weights["critic"], "optimizer_state_dict": {}}
    slim = slim_checkpoint(actor)  # a format-1 checkpoint may lack `phase`
    assert set(slim) == set(POLICY_KEYS) - {"phase"} | {"actor_state_dict"}
    assert slim["actor_state_dict"] is weights["actor"] and slim["iter"] == 849

