"""The committed results/ folder (`legged-fault report runs/ablation --out results`): each checkpoint
walks, the README is the one its JSON files give, and the sweep folder archived in the lab notebook
holds every run it publishes."""

import json
from pathlib import Path

import pytest
import torch

from legged_fault.evaluation.protocol import eval_task, rollout_checkpoint, scenario
from legged_fault.metrics import absolute_tracking_error
from legged_fault.report import readme, slim_checkpoint
from legged_fault.runners.policy_io import history_frames, read_policy_checkpoint

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
# the sweep folder (`runs/ablation`) as git keeps it: a new machine restores it from here
ARCHIVE = ROOT / "docs" / "lab_notebook" / "runs" / "ablation"
# every variant's checkpoint, the default's at least: a folder that lost it fails, not skips
MODELS = sorted({*RESULTS.glob("*/model.pt"), RESULTS / "dreamflex" / "model.pt"})


@pytest.fixture
def one_torch_thread():
    """A few robots gain nothing from more threads; on a busy machine their waits cost 50x."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize("model", MODELS, ids=[m.parent.name for m in MODELS])
def test_each_committed_checkpoint_walks_10_s_at_1_m_s_on_flat_ground(model, one_torch_thread):
    ckpt = read_policy_checkpoint(str(model))
    cfg = eval_task(history_frames(ckpt), 32, "flat", 10.0, 0, ["sim.threads=1"])
    _, (arrays,) = rollout_checkpoint(str(model), ckpt, cfg, [scenario(["none"], 0.0, cfg)], (1.0, 0.0, 0.0), 10.0)
    assert not arrays["done"].any(), f"{int(arrays['done'].any(axis=0).sum())} of 32 robots down"
    ate = absolute_tracking_error(*(torch.from_numpy(arrays[k]) for k in ("base_lin_vel", "command", "done")))
    assert float(ate.max()) < 0.5, f"it does not walk at the command: ATE per robot {ate.tolist()}"


def test_the_committed_readme_is_the_one_its_json_files_give():
    path = RESULTS / "README.md"
    assert path.read_text() == readme(RESULTS), "results/README.md is stale: run `legged-fault report`"


@pytest.mark.parametrize("ate", sorted(RESULTS.glob("ate_*.json")), ids=lambda p: p.stem)
def test_the_notebook_archives_every_published_run(ate):
    data = json.loads(ate.read_text())
    variant, seeds = data["variant"], [entry["seed"] for entry in data["seeds"]]
    for entry in data["seeds"]:
        run = ARCHIVE / variant / f"seed_{entry['seed']}"
        report = json.loads((run / "ate.json").read_text())
        assert report == {k: v for k, v in entry.items() if k != "seed"}, f"{run}/ate.json is not the published one"
        assert (run / Path(report["checkpoint"]).name).is_file() and (run / "config.yaml").is_file()
    # results/<variant>/model.pt is the lowest seed's final checkpoint, cut to its policy
    first = ARCHIVE / variant / f"seed_{min(seeds)}"
    final = first / Path(json.loads((first / "ate.json").read_text())["checkpoint"]).name
    archived = slim_checkpoint(torch.load(final, map_location="cpu", weights_only=False))
    published = torch.load(RESULTS / variant / "model.pt", map_location="cpu", weights_only=False)
    assert archived.keys() == published.keys()
    weights = next(k for k in published if k.endswith("_state_dict"))
    assert all(torch.equal(archived[weights][k], t) for k, t in published[weights].items())
    assert json.loads((ARCHIVE / "sweep.json").read_text())["seeds"][variant][:len(seeds)] == seeds
