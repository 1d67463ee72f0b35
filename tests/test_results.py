"""The committed results/ folder: each checkpoint walks, and the README is the one its JSON files give.
Until `legged-fault report runs/ablation --out results` has written the folder, both are skipped."""

from pathlib import Path

import pytest
import torch

from legged_fault.evaluation.protocol import eval_task, rollout_checkpoint, scenario
from legged_fault.metrics import absolute_tracking_error
from legged_fault.report import readme
from legged_fault.runners.policy_io import history_frames, read_policy_checkpoint

RESULTS = Path(__file__).resolve().parent.parent / "results"
WAITING = "waits for results/, written by `legged-fault report runs/ablation --out results` after the sweep"
MODELS = sorted(RESULTS.glob("*/model.pt"))
README = [RESULTS / "README.md"] if (RESULTS / "README.md").is_file() else []


def _or_skip(paths: list[Path], what: str) -> list:
    return [pytest.param(p, id=p.parent.name) for p in paths] or [
        pytest.param(None, marks=pytest.mark.skip(reason=f"no {what}: {WAITING}"))]


@pytest.fixture
def one_torch_thread():
    """A few robots gain nothing from more threads; on a busy machine their waits cost 50x."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize("model", _or_skip(MODELS, "results/<variant>/model.pt"))
def test_each_committed_checkpoint_walks_10_s_at_1_m_s_on_flat_ground(model, one_torch_thread):
    ckpt = read_policy_checkpoint(str(model))
    cfg = eval_task(history_frames(ckpt), 32, "flat", 10.0, 0, ["sim.threads=1"])
    _, (arrays,) = rollout_checkpoint(str(model), ckpt, cfg, [scenario(["none"], 0.0, cfg)], (1.0, 0.0, 0.0), 10.0)
    assert not arrays["done"].any(), f"{int(arrays['done'].any(axis=0).sum())} of 32 robots down"
    ate = absolute_tracking_error(*(torch.from_numpy(arrays[k]) for k in ("base_lin_vel", "command", "done")))
    assert float(ate.max()) < 0.5, f"it does not walk at the command: ATE per robot {ate.tolist()}"


@pytest.mark.parametrize("path", _or_skip(README, "results/README.md"))
def test_the_committed_readme_is_the_one_its_json_files_give(path):
    assert path.read_text() == readme(path.parent), "results/README.md is stale: run `legged-fault report`"
