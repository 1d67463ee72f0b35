"""The task as a `gymnasium.vector.VectorEnv`, for users of RL libraries other than rsl-rl.

Autoreset is NEXT_STEP, the mode every standard gymnasium wrapper accepts: the step that ends
an episode returns that episode's last observation with `terminated` (a fall) or `truncated`
(the time limit) set; the next step() resets that env, ignores its action, and returns its fresh
observation with reward 0 and both flags False. Observations (one observation group, `policy`
by default), actions and rewards are numpy float32 arrays.

    import gymnasium as gym
    envs = gym.make_vec("legged_fault.envs.gym_adapter:legged_fault/Go1Fault-v0", num_envs=64,
                        vectorization_mode="vector_entry_point", overrides=["terrain.preset=flat"])
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from legged_fault.config import ConfigError, apply_overrides, check_choice
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg

ENV_ID = "legged_fault/Go1Fault-v0"


class FaultLocomotionVectorEnv(VectorEnv):
    """N Go1 robots of FaultLocomotionEnv behind the gymnasium vector API.

    `cfg` is copied (default: the training TaskCfg), `overrides` are `key=value` strings or a dict
    applied to it (e.g. "faults.fault_probability=0"), `obs_group` picks the observation group.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 16, cfg: TaskCfg | None = None, obs_group: str = "policy",
                 overrides: list[str] | dict[str, Any] | None = None):
        cfg = copy.deepcopy(cfg) if cfg is not None else TaskCfg()
        cfg.sim.num_envs = num_envs
        apply_overrides(cfg, overrides or [])
        cfg.auto_reset = False  # done envs wait for the next step(), which resets them here
        self._cfg = cfg
        self.env = FaultLocomotionEnv(cfg)
        groups = list(self.env.get_observations().keys())
        check_choice("observation group", obs_group, groups)
        self.obs_group = obs_group
        self.num_envs = num_envs
        dim = self.env.get_observations()[obs_group].shape[1]
        self.single_observation_space = Box(-np.inf, np.inf, (dim,), np.float32)
        self.single_action_space = Box(-cfg.action_clip, cfg.action_clip, (self.env.num_actions,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)  # envs that ended at the last step
        self._stepped = False  # since the env was built

    def _observation(self) -> np.ndarray:
        return self.env.get_observations()[self.obs_group].cpu().numpy().astype(np.float32, copy=True)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset every env, or those in `options["reset_mask"]`; a seed starts the whole task anew
        (physical variation, curricula and all), exactly as a fresh env built with that seed."""
        super().reset(seed=seed)
        mask = (options or {}).get("reset_mask")
        if seed is not None and mask is not None:
            raise ConfigError("reset: a seed restarts every env; give either seed or options['reset_mask']")
        if seed is not None:
            if self._stepped or seed != self._cfg.seed:
                self._cfg.seed = seed
                self.env = FaultLocomotionEnv(self._cfg)
            self._stepped = False
            ids = np.arange(self.num_envs)
        else:
            ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(self._check_mask(mask))
            if len(ids):
                self.env.reset_envs(torch.from_numpy(ids))
        self._autoreset[ids] = False
        return self._observation(), {}

    def _check_mask(self, mask: Any) -> np.ndarray:
        mask = np.asarray(mask)
        if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
            raise ConfigError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), "
                              f"got {mask.dtype} {mask.shape}")
        return mask

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != self.action_space.shape:
            raise ConfigError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        _, rewards, dones, extras = self.env.step(torch.from_numpy(actions).to(self.env.device))
        self._stepped = True
        truncated = extras["time_outs"].cpu().numpy().copy()
        terminated = dones.bool().cpu().numpy() & ~truncated
        rewards = rewards.cpu().numpy().astype(np.float32, copy=True)
        # NEXT_STEP: the envs that ended last step start again now; their step's result is discarded
        restart = self._autoreset
        if restart.any():
            self.env.reset_envs(torch.from_numpy(np.flatnonzero(restart)))
            rewards[restart], terminated[restart], truncated[restart] = 0.0, False, False
        self._autoreset = terminated | truncated
        return self._observation(), rewards, terminated, truncated, {}


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, vector_entry_point=FaultLocomotionVectorEnv)
