"""Kickstarting (Schmitt et al., 2018): a trained teacher's action means as a second target for the
policy, beside PPO's loss, on the samples whose fault the teacher masters.

The samples are the student's own rollout, so the teacher is asked about the states the student
reaches (as in DAgger), not the ones it would reach itself. A specialist trained on one fault (a
locked front-left calf, say) so passes its gait to the generalist, which keeps learning every
other fault by PPO alone. With `mirror` the teacher of one side teaches the other too: a sample
whose faulty joint is the mirror image of a taught one gets the mirror of the teacher's action on
the mirrored observation (envs/symmetry.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict

from legged_fault.config import ConfigError, check_positive
from legged_fault.envs.robot import JOINT_NAMES, joint_index
from legged_fault.envs.symmetry import TaskMirror
from legged_fault.runners.mirror import mirrored_obs
from legged_fault.runners.policy_io import LoadedPolicy, read_policy_checkpoint
from legged_fault.runners.runner import obs_layout


@dataclass
class KickstartCfg:
    teacher: str = ""  # a checkpoint of `legged-fault train` on this env's observations; "" = off
    joints: str = ""  # the faulty joints whose samples it teaches, comma-separated JOINT_NAMES: "FL_calf"
    mirror: bool = True  # and the samples whose faulty joint is the mirror image of one of them
    # scales the learning rate (PPO's adaptive one) of the step on the mean squared action-mean error, a
    # step of its own after PPO's: under that step's own Adam a scaled loss would change nothing
    weight: float = 1.0
    # > 0: the weight falls linearly to 0 over this many iterations of training and the teacher then
    # rests, so the student's own returns have the last word (Schmitt et al. anneal it too); 0: it stays
    anneal_iterations: int = 0

    @property
    def joint_names(self) -> list[str]:
        return [name.strip() for name in self.joints.split(",") if name.strip()]

    def __post_init__(self) -> None:
        for name in self.joint_names:
            try:
                joint_index(name)
            except ConfigError as exc:
                raise ConfigError(f"algorithm.kickstart.joints: {exc}") from None
        if self.teacher and not self.joint_names:
            raise ConfigError("algorithm.kickstart.teacher needs algorithm.kickstart.joints: the faulty joints it "
                              f"teaches, of {', '.join(JOINT_NAMES)}")
        check_positive("algorithm.kickstart.weight", self.weight)
        if self.anneal_iterations < 0:
            raise ConfigError(f"algorithm.kickstart.anneal_iterations must be >= 0 (0: no annealing), "
                              f"got {self.anneal_iterations}")


def load_teacher(cfg: KickstartCfg, obs: TensorDict, device: str) -> LoadedPolicy:
    """The teacher's deterministic policy, refused in one line if it reads other observations."""
    ckpt = read_policy_checkpoint(cfg.teacher, device)
    if ckpt["obs_layout"] != obs_layout(obs):
        raise ConfigError(f"kickstart teacher {cfg.teacher!r} expects observation groups {ckpt['obs_layout']}, "
                          f"the env gives {obs_layout(obs)}")
    return LoadedPolicy(ckpt, obs.to(device), device)


class Kickstart:
    def __init__(self, cfg: KickstartCfg, teacher: LoadedPolicy, mirror: TaskMirror | None, device: str) -> None:
        self.teacher, self.cfg = teacher, cfg
        self.joints = torch.tensor([joint_index(name) for name in cfg.joint_names], device=device)
        self.mirror = mirror if cfg.mirror else None
        # f_t mirrors as a permutation of the joints: the mirror image of joint j is perm[j]
        self.mirrored_joints = None if self.mirror is None else self.mirror.obs["fault"].perm[self.joints]

    def weight(self, iteration: int) -> float:
        """The step's weight at this iteration of training (0 once annealed out)."""
        if not self.cfg.anneal_iterations:
            return self.cfg.weight
        return self.cfg.weight * max(0.0, 1.0 - iteration / self.cfg.anneal_iterations)

    def targets(self, obs: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
        """(mask of the taught samples, the teacher's action means for them)."""
        faulty = obs["fault"] > 0.5
        own = faulty[:, self.joints].any(dim=-1)
        mirrored = torch.zeros_like(own) if self.mirror is None else faulty[:, self.mirrored_joints].any(dim=-1) & ~own
        taught = own | mirrored
        if not taught.any():
            return taught, faulty.new_zeros(0, faulty.shape[-1], dtype=torch.float32)  # an action per joint
        sub = obs[taught]
        target = self.teacher.act(sub)
        flip = mirrored[taught]
        if flip.any():
            target[flip] = self.mirror.actions(self.teacher.act(mirrored_obs(self.mirror, sub[flip])))
        return taught, target

    def loss(self, actor, obs: TensorDict) -> tuple[torch.Tensor | None, int]:
        """The mean squared error of the actor's action mean against the teacher's on the taught samples
        (None where the batch holds none), and how many samples it taught."""
        taught, target = self.targets(obs)
        count = len(target)
        if count == 0:
            return None, 0
        return F.mse_loss(actor(obs[taught]), target), count
