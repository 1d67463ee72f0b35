"""Reward terms: DreamWaQ's basic set and the five fault-tolerant terms of paper Table I.

Each term is a small function of the task state returning (N,) raw values; its weight lives
in RewardCfg. As in legged_gym (which DreamWaQ's weights assume), the step reward is
sum_i w_i r_i dt, clipped at 0.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field

import torch

# --- task: velocity tracking (legged_gym's exponential kernels) ---


def track_lin_vel(env, sigma: float = 0.25) -> torch.Tensor:
    error = (env.commands.command[:, :2] - env.base_lin_vel[:, :2]).square().sum(1)
    return torch.exp(-error / sigma)


def track_yaw_rate(env, sigma: float = 0.25) -> torch.Tensor:
    return torch.exp(-(env.commands.command[:, 2] - env.base_ang_vel[:, 2]).square() / sigma)


# --- DreamWaQ's style terms ---


def lin_vel_z(env) -> torch.Tensor:
    return env.base_lin_vel[:, 2].square()


def ang_vel_xy(env) -> torch.Tensor:
    return env.base_ang_vel[:, :2].square().sum(1)


def orientation(env) -> torch.Tensor:
    return env.projected_gravity[:, :2].square().sum(1)


def joint_acc(env) -> torch.Tensor:
    return ((env.joint_vel - env.last_joint_vel) / env.dt).square().sum(1)


def joint_power(env) -> torch.Tensor:
    return (env.joint_torque * env.joint_vel).abs().sum(1)


def power_distribution(env) -> torch.Tensor:
    return (env.joint_torque * env.joint_vel).abs().var(dim=1, unbiased=False)


def base_height(env) -> torch.Tensor:
    return (env.base_height - env.cfg.base_height_target).square()


def action_rate(env) -> torch.Tensor:
    return (env.actions - env.last_actions).square().sum(1)


def smoothness(env) -> torch.Tensor:
    return (env.actions - 2.0 * env.last_actions + env.last_last_actions).square().sum(1)


# --- paper Table I: fault-tolerant terms, on normal (n) or faulty (f) legs ---


def feet_air_time(env, target: float = 0.3, min_command: float = 0.1) -> torch.Tensor:
    """sum_n (t_air - t_des) at each touchdown, only while the robot is told to move."""
    touchdown = env.first_contact & env.normal_legs
    reward = ((env.feet_air_time - target) * touchdown).sum(1)
    return reward * (env.commands.command[:, :2].norm(dim=1) > min_command)


def foot_clearance(env, height: float = 0.08) -> torch.Tensor:
    """sum_n (p_z - p_z_des)^2 |v_xy|: swinging feet should pass at the desired height.

    p_z is the foot height in the body frame against the standing foot height + `height` (Table I).
    """
    error = env.foot_pos_body[..., 2] - (env.cfg.standing_foot_z + height)
    speed = env.foot_vel[..., :2].norm(dim=-1)
    return (error.square() * speed * env.normal_legs).sum(1)


def raibert(env, gait_period: float = 0.6) -> torch.Tensor:
    """sum_n |p_xy - p_xy_des|^2, p_des = the leg's hip + v_cmd x half the stance time (body frame)."""
    stance = 0.5 * gait_period
    target = env.hip_xy + env.commands.command[:, None, :2] * (0.5 * stance)
    error = (env.foot_pos_body[..., :2] - target).square().sum(-1)
    return (error * env.normal_legs).sum(1)


def faulty_leg_joint_motion(env) -> torch.Tensor:
    """sum_f (q - q_def)^2 over the joints of a faulty leg: it stays near the default pose."""
    return ((env.joint_pos - env.default_joint_pos).square() * env.faulty_leg_joints).sum(1)


def faulty_leg_contact(env, threshold: float = 1.0) -> torch.Tensor:
    """1 when a faulty leg's foot pushes on the ground harder than `threshold` N."""
    return ((env.foot_force > threshold) & ~env.normal_legs).any(1).float()


@dataclass
class RewardTerm:  # mutable: `--set rewards.terms.<name>.weight=W` (or `.params.<p>=V`) sets it in place
    func: Callable[..., torch.Tensor]
    weight: float
    params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # every keyword of the function, at its default unless given: seen in config.yaml, settable
        defaults = {k: p.default for k, p in inspect.signature(self.func).parameters.items()
                    if p.default is not p.empty}
        self.params = defaults | self.params


def knee_collision(env, threshold: float = 0.1) -> torch.Tensor:
    """Knees on the ground (legged_gym's `collision` on the thighs and calves, force > threshold N)."""
    return (env.body_contact_force[:, 1:] > threshold).float().sum(1)


TASK_TERMS = ("track_lin_vel", "track_yaw_rate")


def default_terms() -> dict[str, RewardTerm]:
    return {
        # DreamWaQ basic rewards (docs/task.md); its own foot clearance is replaced by Table I's
        "track_lin_vel": RewardTerm(track_lin_vel, 1.0),
        "track_yaw_rate": RewardTerm(track_yaw_rate, 0.5),
        "lin_vel_z": RewardTerm(lin_vel_z, -2.0),
        "ang_vel_xy": RewardTerm(ang_vel_xy, -0.05),
        "orientation": RewardTerm(orientation, -0.2),
        "joint_acc": RewardTerm(joint_acc, -2.5e-7),
        "joint_power": RewardTerm(joint_power, -2e-5),
        "base_height": RewardTerm(base_height, -1.0),
        "action_rate": RewardTerm(action_rate, -0.01),
        "smoothness": RewardTerm(smoothness, -0.01),
        "power_distribution": RewardTerm(power_distribution, -1e-6),
        # paper Table I
        "feet_air_time": RewardTerm(feet_air_time, 1.5),
        "foot_clearance": RewardTerm(foot_clearance, -0.5),
        "raibert": RewardTerm(raibert, -1e-5),
        "faulty_leg_joint_motion": RewardTerm(faulty_leg_joint_motion, -0.2),
        "faulty_leg_contact": RewardTerm(faulty_leg_contact, -0.1),
        # off while a knee contact ends the episode (terminations.knee_contact); legged_gym's Go1 charges -1
        "knee_collision": RewardTerm(knee_collision, 0.0),
    }


@dataclass
class RewardCfg:
    # the step reward is their sum clipped at 0, legged_gym's only_positive_rewards; the lab notebook
    # tried it unclipped and Ji et al. (2022)'s exp(penalties) in the clip's place, keeping neither
    terms: dict[str, RewardTerm] = field(default_factory=default_terms)
