"""The committed results/ folder (`legged-fault report runs/ablation --out results`): each checkpoint
walks, and the README is the one its JSON files give."""

from pathlib import Path

import pytest
import torch

from legged_fault.evaluation.protocol import eval_task, rollout_checkpoint, scenario
from legged_fault.metrics import absolute_tracking_error
from legged_fault.report import readme
from legged_fault.runners.policy_io import history_frames, read_policy_checkpoint

RESULTS = Path(__file__).resolve().parent.parent / "results"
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
