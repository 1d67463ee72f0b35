"""A trained policy from a checkpoint, for rollouts, evaluation and export."""

from __future__ import annotations

import torch
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from legged_fault.config import ConfigError
from legged_fault.modules.actors import EstimatorActor
from legged_fault.modules.femnet import OBS_DIM
from legged_fault.runners.runner import obs_layout, read_checkpoint


class LoadedPolicy:
    """The deterministic policy (the action mean) of a checkpoint, in eval mode; `true_inputs`
    (keys of actors.TRUE_INPUTS) feeds it those true values instead of its estimator's."""

    def __init__(self, ckpt: dict, obs: TensorDict, device: str = "cpu", true_inputs: tuple[str, ...] = ()):
        self.variant, self.phase = ckpt["variant"], ckpt.get("phase", "rl")
        cfg = ckpt["train_cfg"]
        role = policy_role(ckpt)
        model_class, model_cfg = resolve_class(cfg[role])
        self.model = model_class(obs, cfg["obs_groups"], role, 12, **model_cfg).to(device)
        self.model.load_state_dict(ckpt[f"{role}_state_dict"])
        self.model.eval()
        self.iteration = ckpt["iter"]
        if true_inputs:
            estimated = self.model.estimated_inputs if isinstance(self.model, EstimatorActor) else ()
            unknown = [name for name in true_inputs if name not in estimated]
            if unknown:
                raise ConfigError(f"true input {unknown[0]!r} is not an estimate of variant {self.variant!r}; "
                                  f"allowed: {', '.join(estimated) or 'none (it estimates nothing)'}")
            self.model.true_inputs = frozenset(true_inputs)

    @torch.no_grad()
    def act(self, obs: TensorDict) -> torch.Tensor:
        return self.model(obs)

    @torch.no_grad()
    def estimates(self, obs: TensorDict) -> dict[str, torch.Tensor]:
        """The estimator's velocity and fault probabilities, for variants that have one."""
        if not isinstance(self.model, EstimatorActor):
            return {}
        est = self.model.estimate(obs)
        out = {"lin_vel": est.lin_vel}
        if est.fault_logits is not None:
            out["fault"] = est.fault_prob
        return out


def policy_role(ckpt: dict) -> str:
    """The network that acts: a distilled student (kim's second phase), else the actor."""
    return "student" if ckpt.get("phase", "rl") == "student" else "actor"


def read_policy_checkpoint(path: str, device: str = "cpu") -> dict:
    """A checkpoint of `legged-fault train`, read and checked (a bad file is one ConfigError line)."""
    ckpt = read_checkpoint(path, device)
    if not isinstance(ckpt, dict) or not {"variant", "train_cfg", "obs_layout"} <= ckpt.keys():
        raise ConfigError(f"checkpoint {path!r} was not written by legged-fault train")
    return ckpt


def history_frames(ckpt: dict) -> int:
    """How many observations the checkpoint's policy reads (its `history` group)."""
    return max(1, ckpt["obs_layout"].get("history", OBS_DIM) // OBS_DIM)


def layout_policy(ckpt: dict, true_inputs: tuple[str, ...] = ()) -> LoadedPolicy:
    """The checkpoint's policy, built from the observation layout it records (no env needed)."""
    obs = TensorDict({group: torch.zeros(1, size) for group, size in ckpt["obs_layout"].items()}, batch_size=[1])
    return LoadedPolicy(ckpt, obs, true_inputs=true_inputs)


def load_policy(path: str, env, device: str = "cpu", ckpt: dict | None = None,
                true_inputs: tuple[str, ...] = ()) -> LoadedPolicy:
    """The checkpoint's policy for `env`; `ckpt`: the checkpoint already read from `path`."""
    ckpt = read_policy_checkpoint(path, device) if ckpt is None else ckpt
    obs = env.get_observations()
    layout = obs_layout(obs)
    if ckpt["obs_layout"] != layout:
        raise ConfigError(f"checkpoint {path!r} expects observation groups {ckpt['obs_layout']}, the env gives "
                          f"{layout}: build the env as it was trained (e.g. its history length)")
    return LoadedPolicy(ckpt, obs.to(device), device, true_inputs)
