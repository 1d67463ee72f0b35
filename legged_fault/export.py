"""`legged-fault export`: the whole policy in one deployable file, and the contract to run it.

The exported module maps the flat observation history (B, H*45), newest first (o_t is its first 45
values), to the action (B, 12) and, for variants that estimate them, the body-frame velocity (B, 3)
and the fault probabilities (B, 12). It is the checkpoint's actor itself, traced: the observation
normaliser, the estimator (FEMNet, CENet or the FT-Net adaptor) with the FiLM modulation, and the
policy MLP's deterministic output. `--format onnx` writes policy.onnx (one file, weights inside),
`--format jit` policy.pt (TorchScript); policy.json beside it is the metadata contract. Before
anything is written, the file is run on random histories and must match the torch model to 1e-5.
"""

from __future__ import annotations

import copy
import io
import json
import logging
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import yaml
from tensordict import TensorDict

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, check_choice, to_plain
from legged_fault.envs.locomotion_env import TaskCfg
from legged_fault.envs.robot import JOINT_KINDS, JOINT_NAMES
from legged_fault.modules.actors import EstimatorActor
from legged_fault.modules.femnet import OBS_DIM
from legged_fault.runners.policy_io import LoadedPolicy, layout_policy, read_policy_checkpoint

FILES = {"onnx": "policy.onnx", "jit": "policy.pt"}
METADATA = "policy.json"
TOLERANCE = 1e-5  # max abs difference between the file's outputs and the torch model's
CHECK_HISTORIES = 16
SDK_LEGS = ("FR", "FL", "RR", "RL")  # the Unitree SDK's motor order: FR_0..2, FL_0..2, RR_0..2, RL_0..2
SDK_JOINTS = tuple(f"{leg}_{kind}" for leg in SDK_LEGS for kind in JOINT_KINDS)
# o_t's terms: size and what the robot must provide (before the scale; the model normalises inside)
OBS_TERMS = {
    "base_ang_vel": (3, "body angular velocity (IMU gyroscope), rad/s, body frame"),
    "projected_gravity": (3, "unit gravity vector in the body frame (from the IMU orientation)"),
    "command": (3, "commanded vx, vy (m/s, body frame) and yaw rate (rad/s)"),
    "joint_pos": (12, "joint angle minus default_joint_pos, rad, joint_names order"),
    "joint_vel": (12, "joint velocity, rad/s, joint_names order"),
    "last_action": (12, "the previous action, clipped to +-action_clip, as sent (zeros at start-up)"),
}


class DeployedPolicy(nn.Module):
    """history (B, H*45), newest first -> (actions, [lin_vel], [fault_prob]), by the actor's own forward."""

    def __init__(self, policy: LoadedPolicy, history_dim: int):
        super().__init__()
        model = policy.model
        foreign = [group for group in model.obs_groups if group != "policy"]
        if foreign:
            raise ConfigError(f"variant {policy.variant!r} ({policy.phase}) reads {', '.join(foreign)} observations, "
                              "which a robot does not measure: only policies of o_t and its history export")
        self.model = copy.deepcopy(model).eval()
        self.history_group = getattr(model, "history_group", None)
        self.history_dim = history_dim
        self.output_names = ["actions"]
        if isinstance(model, EstimatorActor):
            self.output_names.append("lin_vel")
            if "fault" in model.estimated_inputs:
                self.output_names.append("fault_prob")
        self.eval()

    def forward(self, history: torch.Tensor) -> tuple[torch.Tensor, ...]:
        obs = {"policy": history[:, :OBS_DIM]}  # the env's o_t is the history's newest frame
        if self.history_group:
            obs[self.history_group] = history
        actions = self.model(obs)
        if len(self.output_names) == 1:
            return (actions,)
        est = self.model.last_estimate  # set by that forward: the estimator is not run twice
        return (actions, est.lin_vel) + ((est.fault_prob,) if len(self.output_names) == 3 else ())


def to_onnx(module: DeployedPolicy) -> bytes:
    example = (torch.zeros(1, module.history_dim),)
    quiet = logging.getLogger("torch.onnx")  # it warns about torchvision operators we never use
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*treespec.*")  # torch.export's own deprecation notice
            program = torch.onnx.export(module, example, dynamo=True, input_names=["history"],
                                        output_names=module.output_names, dynamic_shapes=({0: "batch"},),
                                        verbose=False)
    finally:
        quiet.setLevel(level)
    return program.model_proto.SerializeToString()  # the weights are initializers inside: one file


@contextmanager
def torchscript():
    """TorchScript is deprecated in torch 2.13, yet it is what libtorch (C++) deployments load."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*torch\.jit.*")
        yield


def to_jit(module: DeployedPolicy) -> bytes:
    buffer = io.BytesIO()
    with torchscript():
        torch.jit.save(torch.jit.trace(module, (torch.zeros(1, module.history_dim),)), buffer)
    return buffer.getvalue()


def run_onnx(data: bytes, history: np.ndarray) -> list[np.ndarray]:
    """Run the ONNX file with onnx's reference evaluator (onnxruntime is for the robot and the tests)."""
    import onnx
    from onnx.reference import ReferenceEvaluator

    return ReferenceEvaluator(onnx.load_from_string(data)).run(None, {"history": history})


def run_jit(data: bytes, history: np.ndarray) -> list[np.ndarray]:
    with torch.no_grad(), torchscript():
        outputs = torch.jit.load(io.BytesIO(data))(torch.from_numpy(history))
    return [o.numpy() for o in outputs]


def reference_outputs(policy: LoadedPolicy, module: DeployedPolicy, history: torch.Tensor) -> list[np.ndarray]:
    """The torch model's outputs, through the same API the rollouts use."""
    groups = {"policy": history[:, :OBS_DIM]} | ({module.history_group: history} if module.history_group else {})
    obs = TensorDict(groups, batch_size=[len(history)])
    est = policy.estimates(obs)
    values = {"actions": policy.act(obs), "lin_vel": est.get("lin_vel"), "fault_prob": est.get("fault")}
    return [values[name].numpy() for name in module.output_names]


def check_export(data: bytes, fmt: str, policy: LoadedPolicy, module: DeployedPolicy, seed: int = 0) -> float:
    """Max abs difference from the torch model on random histories; over TOLERANCE is an error."""
    history = torch.randn(CHECK_HISTORIES, module.history_dim, generator=torch.Generator().manual_seed(seed))
    exported = (run_onnx if fmt == "onnx" else run_jit)(data, history.numpy())
    expected = reference_outputs(policy, module, history)
    error = max(float(np.abs(a - b).max()) for a, b in zip(exported, expected, strict=True))
    if not error < TOLERANCE:
        raise RuntimeError(f"the {fmt} export differs from the torch model by {error:.3g} (> {TOLERANCE}): not written")
    return error


def training_task(checkpoint: str) -> tuple[dict, str]:
    """The task the checkpoint was trained in: the run's config.yaml (`legged-fault train` writes it
    beside the checkpoints; kim's teacher one folder down), else the project's defaults."""
    for folder in (Path(checkpoint).parent, Path(checkpoint).parent.parent):
        config = folder / "config.yaml"
        if config.is_file():
            task = (yaml.safe_load(config.read_text()) or {}).get("task")
            if isinstance(task, dict):
                return task, str(config)
    return to_plain(TaskCfg()), "legged_fault's default task (no config.yaml beside the checkpoint)"


def observation_layout(task: dict) -> list[dict]:
    terms, start = [], 0
    for name, term in task["observations"]["policy"].items():
        if name not in OBS_TERMS:
            raise ConfigError(f"observation term {name!r} has no deployment description; known: {', '.join(OBS_TERMS)}")
        size, meaning = OBS_TERMS[name]
        terms.append({"name": name, "slice": [start, start + size], "scale": term["scale"], "meaning": meaning})
        start += size
    if start != OBS_DIM:
        raise ConfigError(f"the policy observation has {start} values, the exported model expects {OBS_DIM}")
    return terms


def metadata(checkpoint: str, ckpt: dict, module: DeployedPolicy, check_error: float) -> dict:
    task, source = training_task(checkpoint)
    sim, robot = task["sim"], task["sim"]["robot"]
    frames = module.history_dim // OBS_DIM
    shapes = {"actions": 12, "lin_vel": 3, "fault_prob": 12}
    meanings = {"actions": "a_t: q_des = default_joint_pos + action_scale * clip(a_t, +-action_clip)",
                "lin_vel": "estimated body-frame linear velocity, m/s", "fault_prob": "estimated fault probability per "
                "joint (joint_names order); above 0.5 means the joint has failed"}
    return {
        "checkpoint": checkpoint, "variant": ckpt["variant"], "iteration": ckpt["iter"], "task_source": source,
        "input": {"name": "history", "shape": [1, module.history_dim], "dtype": "float32", "frames": frames,
                  "order": "newest first: values [0:45] are o_t, [45:90] o_{t-1}, ...",
                  "start_up": "at start-up (and after any reset) fill every frame with the first observation"},
        "outputs": [{"name": n, "shape": [1, shapes[n]], "meaning": meanings[n]} for n in module.output_names],
        "missing_outputs": {n: f"variant {ckpt['variant']!r} does not estimate it" for n in shapes
                            if n not in module.output_names},
        "observation": {"size": OBS_DIM, "terms": observation_layout(task),
                        "value": "term value x scale, concatenated in slice order; no noise at deployment (training "
                                 "added uniform noise), no normalisation (the model normalises inside)"},
        "joint_names": list(JOINT_NAMES),
        "unitree_sdk_joint_names": list(SDK_JOINTS),
        "sdk_from_ours": [JOINT_NAMES.index(n) for n in SDK_JOINTS],  # sdk[k] = ours[sdk_from_ours[k]]
        "ours_from_sdk": [SDK_JOINTS.index(n) for n in JOINT_NAMES],  # ours[i] = sdk[ours_from_sdk[i]]
        "default_joint_pos": robot["default_joint_pos"], "action_scale": task["action_scale"],
        "action_clip": task["action_clip"], "kp": robot["kp"], "kd": robot["kd"],
        "pd_law": "tau = clip(kp (q_des - q) - kd qdot, +-torque_limits)", "torque_limits": robot["torque_limits"],
        "control_rate_hz": 1.0 / (sim["timestep"] * sim["decimation"]), "pd_rate_hz": 1.0 / sim["timestep"],
        "export_check": {"histories": CHECK_HISTORIES, "max_abs_diff": check_error, "tolerance": TOLERANCE},
    }


def export_policy(checkpoint: str, fmt: str, out: str) -> dict[str, Path]:
    """Check the input, export, check the file against torch, then write it and policy.json atomically."""
    check_choice("export format", fmt, FILES)
    folder = Path(out)
    if (folder.exists() and not folder.is_dir()) or not folder.parent.resolve().is_dir():
        raise ConfigError(f"--out {out!r} must be a folder, or a new one inside a folder that exists")
    ckpt = read_policy_checkpoint(checkpoint)
    policy = layout_policy(ckpt)
    module = DeployedPolicy(policy, ckpt["obs_layout"].get("history", OBS_DIM))
    data = (to_onnx if fmt == "onnx" else to_jit)(module)
    error = check_export(data, fmt, policy, module)
    folder.mkdir(exist_ok=True)
    paths = {fmt: folder / FILES[fmt], "metadata": folder / METADATA}
    write_atomic(paths[fmt], lambda f: f.write(data))
    contract = json.dumps(metadata(checkpoint, ckpt, module, error), indent=2)
    write_atomic(paths["metadata"], lambda f: f.write(contract.encode()))
    print(f"export: {ckpt['variant']} -> {paths[fmt]} ({len(data) / 1e3:.0f} kB; outputs "
          f"{', '.join(module.output_names)}; max abs diff from torch {error:.1e}) and {paths['metadata']}")
    return paths
