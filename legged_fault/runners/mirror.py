"""PPO's symmetry augmentation for our env: every minibatch gets its left-right mirrored samples
(envs/symmetry.py) appended, by `augment` (rsl-rl's data augmentation function) or, for the
observations, by the storage once per update (runners/storage.py)."""

from __future__ import annotations

from functools import partial

import torch
import torch.nn.functional as F
from rsl_rl.algorithms import PPO
from rsl_rl.extensions import Symmetry
from tensordict import TensorDict

from legged_fault.envs.symmetry import TaskMirror
from legged_fault.runners.storage import ShuffledStorage

NEXT_OBS = "next_policy"  # o_{t+1}, laid out as o_t: EstimatorPPO's reconstruction target


def mirrored_obs(mirror: TaskMirror, obs: TensorDict) -> TensorDict:
    """Every observation group of a batch under the left-right mirror."""
    groups = {key: mirror.obs["policy" if key == NEXT_OBS else key](value) for key, value in obs.items()}
    return TensorDict(groups, batch_size=obs.batch_size, device=obs.device)


def augment(env, obs: TensorDict | None = None, actions: torch.Tensor | None = None):
    """(obs, actions) -> ([obs; mirrored obs], [actions; mirrored actions]); either may be None."""
    mirror = env.mirror
    if obs is not None:
        obs = torch.cat([obs, mirrored_obs(mirror, obs)])
    if actions is not None:
        actions = torch.cat([actions, mirror.actions(actions)])
    return obs, actions


def symmetry_cfg() -> dict:
    """rsl-rl's `symmetry_cfg`: mirrored samples join the PPO loss (no separate mirror loss)."""
    return {"use_data_augmentation": True, "use_mirror_loss": False,
            "data_augmentation_func": "legged_fault.runners.mirror:augment"}


class _LoggedGap(Symmetry):
    """rsl-rl's augmentation with the mirrored observations the storage joined once per update
    (runners/storage.py), and the logged gap |pi(mirrored o) - mirrored pi(o)|^2 read off the
    update's own forward pass over the doubled batch (rsl-rl's runs the actor over it once more,
    for the log alone)."""

    def augment_batch(self, batch, original_batch_size: int) -> None:
        augmented = getattr(batch, "augmented_observations", None)
        if augmented is None:
            return super().augment_batch(batch, original_batch_size)
        _, batch.actions = self.data_augmentation_func(env=self.env, actions=batch.actions)
        batch.observations = augmented
        # as rsl-rl's: the rest of the rollout repeated for the mirrored half
        for name in ("old_actions_log_prob", "values", "advantages", "returns"):
            setattr(batch, name, getattr(batch, name).repeat(2, 1))

    def compute_loss(self, actor, batch, original_batch_size: int) -> torch.Tensor:
        mean, n = actor.output_mean.detach(), original_batch_size
        return F.mse_loss(mean[n:], self.env.mirror.actions(mean[:n]))


class MirrorPPO(PPO):
    """rsl-rl's PPO (every variant's, and EstimatorPPO's base), its minibatches gathered once per
    update (runners/storage.py); with `symmetry_cfg` (data augmentation only) it logs the mirror
    gap for free."""

    def __init__(self, actor, critic, storage, symmetry_cfg: dict | None = None, **ppo_cfg) -> None:
        super().__init__(actor, critic, ShuffledStorage.adopt(storage), symmetry_cfg=symmetry_cfg, **ppo_cfg)
        if symmetry_cfg:
            if symmetry_cfg.get("use_mirror_loss") or not symmetry_cfg.get("use_data_augmentation"):
                raise ValueError("MirrorPPO supports the data augmentation alone (no mirror loss)")
            self.symmetry = _LoggedGap(**symmetry_cfg)
            self.storage.mirror = partial(mirrored_obs, self.symmetry.env.mirror)
