"""`legged-fault export` and `bench export`: the files match the torch model, the contract is complete."""

import json

import numpy as np
import onnxruntime
import pytest
import torch
from tensordict import TensorDict

from legged_fault import cli
from legged_fault.envs.robot import JOINT_NAMES
from legged_fault.runners.policy_io import layout_policy, read_policy_checkpoint

HISTORY = 6 * 45
pytestmark = pytest.mark.filterwarnings("ignore:.*torch.jit.*:DeprecationWarning")  # loading the .pt here


@pytest.fixture(scope="module")
def exported(tmp_path_factory, tiny_checkpoint):
    folder = tmp_path_factory.mktemp("export") / "go1_policy"  # a new folder: export makes it
    for fmt in ("onnx", "jit"):
        assert cli.main(["export", "--checkpoint", str(tiny_checkpoint), "--format", fmt, "--out", str(folder)]) == 0
    return folder


def torch_outputs(checkpoint, history: torch.Tensor) -> list[np.ndarray]:
    """The checkpoint's policy as the rollouts run it: action, velocity and fault estimates."""
    policy = layout_policy(read_policy_checkpoint(str(checkpoint)))
    obs = TensorDict({"policy": history[:, :45], "history": history}, batch_size=[len(history)])
    est = policy.estimates(obs)
    return [policy.act(obs).numpy(), est["lin_vel"].numpy(), est["fault"].numpy()]


def random_histories(n: int) -> torch.Tensor:
    return torch.randn(n, HISTORY, generator=torch.Generator().manual_seed(7))


def test_the_folder_holds_one_model_file_per_format_and_the_metadata(exported):
    assert sorted(p.name for p in exported.iterdir()) == ["policy.json", "policy.onnx", "policy.pt"]


@pytest.mark.parametrize("batch", [1, 8])
def test_onnx_runs_in_onnxruntime_and_matches_torch(exported, tiny_checkpoint, batch):
    session = onnxruntime.InferenceSession(str(exported / "policy.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["history"]
    assert [o.name for o in session.get_outputs()] == ["actions", "lin_vel", "fault_prob"]
    history = random_histories(batch)
    got = session.run(None, {"history": history.numpy()})
    for a, b in zip(got, torch_outputs(tiny_checkpoint, history), strict=True):
        assert a.shape == b.shape and np.abs(a - b).max() < 1e-5


def test_both_files_carry_the_trained_film(exported, tiny_checkpoint):
    ckpt = read_policy_checkpoint(str(tiny_checkpoint))
    assert ckpt["actor_state_dict"]["estimator.film.2.weight"].abs().sum() > 0  # trained away from zero
    identity = layout_policy(ckpt)
    torch.nn.init.zeros_(identity.model.estimator.film[-1].weight)
    torch.nn.init.zeros_(identity.model.estimator.film[-1].bias)
    history = random_histories(8)
    without = identity.act(TensorDict({"policy": history[:, :45], "history": history}, batch_size=[8])).numpy()
    session = onnxruntime.InferenceSession(str(exported / "policy.onnx"), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        jit = torch.jit.load(str(exported / "policy.pt"))(history)[0].numpy()
    files = [session.run(None, {"history": history.numpy()})[0], jit]
    for actions in files:
        np.testing.assert_allclose(actions, torch_outputs(tiny_checkpoint, history)[0], atol=1e-5)
        assert np.abs(actions - without).max() > 1e-4


def test_torchscript_matches_torch(exported, tiny_checkpoint):
    model = torch.jit.load(str(exported / "policy.pt"))
    history = random_histories(8)
    with torch.no_grad():
        got = [o.numpy() for o in model(history)]
    for a, b in zip(got, torch_outputs(tiny_checkpoint, history), strict=True):
        assert a.shape == b.shape and np.abs(a - b).max() < 1e-5


def test_metadata_is_the_deployment_contract(exported, tiny_checkpoint):
    meta = json.loads((exported / "policy.json").read_text())
    assert meta["variant"] == "dreamflex" and meta["task_source"].endswith("config.yaml")
    assert meta["input"]["shape"] == [1, HISTORY] and meta["input"]["frames"] == 6
    assert "newest first" in meta["input"]["order"] and "first observation" in meta["input"]["start_up"]
    assert [o["name"] for o in meta["outputs"]] == ["actions", "lin_vel", "fault_prob"] and not meta["missing_outputs"]
    assert meta["joint_names"] == list(JOINT_NAMES)
    sdk = meta["unitree_sdk_joint_names"]
    assert sdk[:3] == ["FR_hip", "FR_thigh", "FR_calf"] and sdk[9:] == ["RL_hip", "RL_thigh", "RL_calf"]
    ours = np.arange(12)
    assert [JOINT_NAMES[i] for i in ours[meta["sdk_from_ours"]]] == sdk  # sdk[k] = ours[sdk_from_ours[k]]
    assert ours[meta["sdk_from_ours"]][meta["ours_from_sdk"]].tolist() == ours.tolist()
    assert meta["default_joint_pos"][:3] == [0.1, 0.8, -1.5] and meta["action_scale"] == 0.25
    assert (meta["kp"], meta["kd"], meta["control_rate_hz"], meta["pd_rate_hz"]) == (28.5, 0.72, 50.0, 200.0)
    assert meta["torque_limits"][:3] == [23.7, 23.7, 35.55]
    terms = meta["observation"]["terms"]
    assert [t["name"] for t in terms] == ["base_ang_vel", "projected_gravity", "command", "joint_pos", "joint_vel",
                                          "last_action"]
    assert terms[0] == terms[0] | {"slice": [0, 3], "scale": 0.25} and terms[-1]["slice"] == [33, 45]
    assert terms[2]["scale"] == [2.0, 2.0, 0.25] and "no noise" in meta["observation"]["value"]
    assert meta["export_check"]["max_abs_diff"] < 1e-5


def test_bench_export_reports_latency_for_both_files(exported, capsys):
    assert cli.main(["bench", "export", str(exported), "--steps", "20", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["batch"] == 1 and result["threads"] == 1
    for fmt in ("jit", "onnx"):
        assert 0 < result[fmt]["median_ms"] < 20.0


def test_a_variant_without_fault_estimates_exports_what_it_has(tmp_path, tiny_run):
    folder = tmp_path / "cenet"
    assert cli.main(["export", "--checkpoint", str(tiny_run("no_fault_vector")), "--format", "jit", "--out",
                     str(folder)]) == 0
    meta = json.loads((folder / "policy.json").read_text())
    assert [o["name"] for o in meta["outputs"]] == ["actions", "lin_vel"]
    assert list(meta["missing_outputs"]) == ["fault_prob"]
    outputs = torch.jit.load(str(folder / "policy.pt"))(random_histories(2))
    assert [tuple(o.shape) for o in outputs] == [(2, 12), (2, 3)]


def test_the_ftnet_adaptor_exports_to_onnx_and_matches_torch(tmp_path, tiny_run):
    """Its 50-frame convolutions (the first read as a channels-last image) run in onnxruntime."""
    checkpoint, folder = tiny_run("ftnet"), tmp_path / "ftnet"
    assert cli.main(["export", "--checkpoint", str(checkpoint), "--format", "onnx", "--out", str(folder)]) == 0
    session = onnxruntime.InferenceSession(str(folder / "policy.onnx"), providers=["CPUExecutionProvider"])
    history = torch.randn(4, 50 * 45, generator=torch.Generator().manual_seed(7))
    got = session.run(None, {"history": history.numpy()})
    for a, b in zip(got, torch_outputs(checkpoint, history), strict=True):
        assert a.shape == b.shape and np.abs(a - b).max() < 1e-5


def test_a_policy_of_privileged_observations_is_refused(tmp_path, tiny_run, capsys):
    argv = ["export", "--checkpoint", str(tiny_run("oracle")), "--format", "onnx", "--out", str(tmp_path / "e")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "reads privileged observations" in err
    assert not (tmp_path / "e").exists()


@pytest.mark.parametrize("argv, words", [
    (["export", "--checkpoint", "{tmp}/nowhere.pt", "--format", "onnx", "--out", "{tmp}/e"], ["does not exist"]),
    (["export", "--checkpoint", "{corrupt}", "--format", "jit", "--out", "{tmp}/e"], ["cannot load checkpoint"]),
    (["export", "--checkpoint", "{ckpt}", "--format", "onnx", "--out", "{tmp}/no/such/e"], ["--out", "folder"]),
    (["bench", "export", "{tmp}"], ["no exported policy", "legged-fault export"]),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, tiny_checkpoint, capsys, argv, words):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x80\x02garbage")
    filled = [a.format(tmp=tmp_path, corrupt=corrupt, ckpt=tiny_checkpoint) for a in argv]
    assert cli.main(filled) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("legged-fault: error: "), err
    assert all(word in err for word in words), err
    assert not (tmp_path / "e").exists()
