"""Reward terms on hand-built states: each has the zero point and sign its formula says, and the
weights of DreamWaQ and of the paper's Table I."""

from types import SimpleNamespace

import pytest
import torch

from legged_fault.config import ConfigError, apply_overrides
from legged_fault.envs import rewards as R
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg
from tests.task_helpers import random_actions, task_cfg

DEFAULT_POS = torch.tensor([0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5])
HIP_XY = torch.tensor([[0.1881, 0.12675], [0.1881, -0.12675], [-0.1881, 0.12675], [-0.1881, -0.12675]])
DT = 0.02


def state(n: int = 2, command=(0.0, 0.0, 0.0), faulty_leg: int | None = None) -> SimpleNamespace:
    """A robot standing still at the reward terms' zero points, commanded `command`; one leg may be faulty."""
    cfg = TaskCfg()
    normal = torch.ones(n, 4, dtype=torch.bool)
    if faulty_leg is not None:
        normal[:, faulty_leg] = False
    stance = 0.5 * 0.6  # half of raibert()'s default gait period
    foot_xy = HIP_XY + torch.tensor(command[:2]) * (0.5 * stance)
    foot_z = torch.full((4, 1), cfg.standing_foot_z)
    return SimpleNamespace(
        cfg=cfg, dt=DT,
        commands=SimpleNamespace(command=torch.tensor(command).expand(n, 3).clone()),
        base_lin_vel=torch.tensor([command[0], command[1], 0.0]).expand(n, 3).clone(),
        base_ang_vel=torch.tensor([0.0, 0.0, command[2]]).expand(n, 3).clone(),
        projected_gravity=torch.tensor([0.0, 0.0, -1.0]).expand(n, 3).clone(),
        base_height=torch.full((n,), cfg.base_height_target),
        joint_pos=DEFAULT_POS.expand(n, 12).clone(), default_joint_pos=DEFAULT_POS,
        joint_targets=DEFAULT_POS.expand(n, 12).clone(),
        joint_vel=torch.zeros(n, 12), last_joint_vel=torch.zeros(n, 12), joint_torque=torch.zeros(n, 12),
        actions=torch.zeros(n, 12), last_actions=torch.zeros(n, 12), last_last_actions=torch.zeros(n, 12),
        feet_air_time=torch.zeros(n, 4), first_contact=torch.zeros(n, 4, dtype=torch.bool),
        foot_pos_body=torch.cat([foot_xy, foot_z], 1).expand(n, 4, 3).clone(),
        foot_vel=torch.zeros(n, 4, 3), foot_height=torch.zeros(n, 4), foot_force=torch.zeros(n, 4),
        hip_xy=HIP_XY, normal_legs=normal, faulty_leg_joints=(~normal).repeat_interleave(3, dim=1).float(),
    )


PENALTIES = ["lin_vel_z", "ang_vel_xy", "orientation", "joint_acc", "joint_power", "power_distribution",
             "base_height", "action_rate", "smoothness", "foot_clearance", "raibert", "faulty_leg_joint_motion",
             "faulty_leg_contact"]


def test_weights_are_dreamwaqs_and_table_is():
    weights = {name: term.weight for name, term in R.default_terms().items()}
    assert weights == {
        "track_lin_vel": 1.0, "track_yaw_rate": 0.5, "lin_vel_z": -2.0, "ang_vel_xy": -0.05, "orientation": -0.2,
        "joint_acc": -2.5e-7, "joint_power": -2e-5, "base_height": -1.0, "action_rate": -0.01, "smoothness": -0.01,
        "power_distribution": -1e-6,
        # paper Table I
        "feet_air_time": 1.5, "foot_clearance": -0.5, "raibert": -1e-5, "faulty_leg_joint_motion": -0.2,
        "faulty_leg_contact": -0.1,
        # off while a knee on the ground ends the episode (terminations.knee_contact)
        "knee_collision": 0.0,
    }
    assert set(R.TASK_TERMS) == {"track_lin_vel", "track_yaw_rate"}


@pytest.mark.parametrize("command", [(0.0, 0.0, 0.0), (0.8, -0.3, 0.5)])
def test_every_term_is_at_its_zero_point_on_the_ideal_state(command):
    env = state(command=command, faulty_leg=1)
    for name in PENALTIES + ["feet_air_time"]:
        value = R.default_terms()[name].func(env)
        assert value.shape == (2,)
        assert torch.equal(value, torch.zeros(2)), (name, value)
    # tracking is perfect: both kernels at their maximum 1
    assert torch.allclose(R.track_lin_vel(env), torch.ones(2))
    assert torch.allclose(R.track_yaw_rate(env), torch.ones(2))


def test_tracking_rewards_fall_with_the_error():
    env = state(command=(1.0, 0.0, 0.5))
    env.base_lin_vel[0, 0] = 0.5  # 0.5 m/s short
    env.base_ang_vel[0, 2] = 0.0  # 0.5 rad/s short
    assert R.track_lin_vel(env)[0].item() == pytest.approx(torch.exp(torch.tensor(-0.25 / 0.25)).item())
    assert R.track_yaw_rate(env)[0].item() == pytest.approx(torch.exp(torch.tensor(-0.25 / 0.25)).item())
    assert R.track_lin_vel(env)[1] == 1.0 and R.track_yaw_rate(env)[1] == 1.0
    # the z velocity is not tracked, it is penalised
    env.base_lin_vel[1, 2] = 0.3
    assert R.track_lin_vel(env)[1] == 1.0 and R.lin_vel_z(env)[1].item() == pytest.approx(0.09)


def _perturb(env, name: str) -> None:
    """Move env 0 away from the zero point of term `name` (env 1 stays there)."""
    if name == "lin_vel_z":
        env.base_lin_vel[0, 2] = -0.4
    elif name == "ang_vel_xy":
        env.base_ang_vel[0, :2] = torch.tensor([0.3, -0.2])
    elif name == "orientation":
        env.projected_gravity[0] = torch.tensor([0.2, 0.0, -0.98])
    elif name == "joint_acc":
        env.joint_vel[0, 4] = 1.0  # from rest in one step
    elif name == "joint_power":
        env.joint_torque[0, 2], env.joint_vel[0, 2] = -5.0, 2.0  # |tau qdot|: braking counts too
    elif name == "power_distribution":
        env.joint_torque[0, :2], env.joint_vel[0, :2] = 3.0, 1.0  # uneven power across joints
    elif name == "base_height":
        env.base_height[0] -= 0.05
    elif name == "action_rate":
        env.actions[0, 0] = 0.5
    elif name == "smoothness":
        env.last_actions[0, 0] = 0.5  # a spike: a_t - 2 a_{t-1} + a_{t-2} != 0
    elif name == "foot_clearance":
        env.foot_vel[0, 0, 0] = 1.0  # a healthy foot swings at the standing height, not 8 cm up
    elif name == "raibert":
        env.foot_pos_body[0, 2, 0] += 0.1
    elif name == "faulty_leg_joint_motion":
        env.joint_pos[0, 4] += 0.3  # FR thigh, on the faulty leg, 0.3 rad off its target
    elif name == "faulty_leg_contact":
        env.foot_force[0, 1] = 20.0  # the faulty FR foot on the ground


# each penalty's value for env 0 after _perturb, by its formula (env 1 stays at the zero point)
EXPECTED = {
    "lin_vel_z": 0.16, "ang_vel_xy": 0.13, "orientation": 0.04, "joint_acc": (1.0 / DT) ** 2,
    "joint_power": 10.0, "power_distribution": 1.25,  # powers (3, 3, 0 x 10): mean 0.5, variance 1.25
    "base_height": 0.0025, "action_rate": 0.25, "smoothness": 1.0,
    "foot_clearance": 0.08**2 * 1.0,  # 8 cm below the clearance height, swinging at 1 m/s
    "raibert": 0.01, "faulty_leg_joint_motion": 0.09, "faulty_leg_contact": 1.0,
}


@pytest.mark.parametrize("name", PENALTIES)
def test_penalty_terms_follow_their_formula_and_are_weighted_negative(name):
    env = state(command=(0.5, 0.0, 0.0), faulty_leg=1)
    _perturb(env, name)
    term = R.default_terms()[name]
    value = term.func(env, **term.params)
    assert value[0].item() == pytest.approx(EXPECTED[name], rel=1e-5), (name, value)
    assert value[1] == 0
    assert term.weight < 0


def test_knee_collision_counts_the_knees_on_the_ground_not_the_trunk():
    env = state()
    env.body_contact_force = torch.zeros(2, 5)  # trunk, then the FL, FR, RL, RR knees (N)
    env.body_contact_force[0] = torch.tensor([50.0, 20.0, 0.0, 0.05, 3.0])  # 0.05 N: under the 0.1 N threshold
    assert R.knee_collision(env).tolist() == [2.0, 0.0]
    assert R.knee_collision(env, threshold=10.0).tolist() == [1.0, 0.0]


def test_feet_air_time_rewards_long_steps_of_normal_legs_only_while_moving():
    env = state(command=(0.5, 0.0, 0.0), faulty_leg=1)
    env.first_contact[:, 0] = True  # FL touches down
    env.feet_air_time[0, 0], env.feet_air_time[1, 0] = 0.5, 0.1  # after a long and a short step
    value = R.feet_air_time(env)
    assert value[0].item() == pytest.approx(0.2) and value[1].item() == pytest.approx(-0.2)
    env.feet_air_time[:, 0] = 0.3  # the target air time: zero
    assert torch.allclose(R.feet_air_time(env), torch.zeros(2), atol=1e-7)
    # the faulty FR leg's touchdowns do not count
    env.first_contact[:, 0], env.first_contact[:, 1], env.feet_air_time[:, 1] = False, True, 0.6
    assert torch.equal(R.feet_air_time(env), torch.zeros(2))
    # standing still (zero command): no air-time reward
    env = state(command=(0.0, 0.0, 0.0))
    env.first_contact[:, 0], env.feet_air_time[:, 0] = True, 0.6
    assert torch.equal(R.feet_air_time(env), torch.zeros(2))
    assert R.default_terms()["feet_air_time"].weight > 0


def test_normal_leg_terms_ignore_the_faulty_leg_and_faulty_terms_ignore_normal_legs():
    env = state(command=(0.5, 0.0, 0.0), faulty_leg=1)
    env.foot_vel[:, 1, 0] = 1.0  # the faulty FR foot swings low
    env.foot_pos_body[:, 1, 0] += 0.2  # and far from its Raibert point
    assert torch.equal(R.foot_clearance(env), torch.zeros(2)) and torch.equal(R.raibert(env), torch.zeros(2))
    env.joint_pos[:, 0] += 0.3  # FL hip: a normal leg moves
    env.foot_force[:, [0, 2, 3]] = 40.0  # normal feet on the ground
    assert torch.equal(R.faulty_leg_joint_motion(env), torch.zeros(2))
    assert torch.equal(R.faulty_leg_contact(env), torch.zeros(2))
    env.foot_force[:, 1] = 0.9  # below the 1 N threshold
    assert torch.equal(R.faulty_leg_contact(env), torch.zeros(2))


def test_faulty_leg_joint_motion_charges_the_faulty_legs_distance_from_the_default_pose():
    env = state(command=(0.5, 0.0, 0.0), faulty_leg=1)
    # the faulty FR leg lifted: hip and thigh 0.3 and 0.6 rad off the default pose
    env.joint_pos[:, 3:5] += torch.tensor([0.3, 0.6])
    torch.testing.assert_close(R.faulty_leg_joint_motion(env), torch.full((2,), 0.3**2 + 0.6**2))
    env.joint_pos[0, 5] -= 0.2  # and the first robot's calf
    env.joint_pos[:, 6] += 0.5  # a normal leg's motion costs nothing
    lifted = 0.3**2 + 0.6**2
    torch.testing.assert_close(R.faulty_leg_joint_motion(env), torch.tensor([lifted + 0.2**2, lifted]))


def test_foot_clearance_at_the_desired_height_is_zero_even_while_swinging():
    env = state(command=(0.5, 0.0, 0.0))
    env.foot_vel[:, 0, 0] = 1.0
    env.foot_pos_body[:, 0, 2] = env.cfg.standing_foot_z + 0.08
    assert torch.allclose(R.foot_clearance(env), torch.zeros(2), atol=1e-12)


def test_a_terms_weight_and_params_are_set_by_dotted_overrides():
    cfg = apply_overrides(TaskCfg(), ["rewards.terms.foot_clearance.weight=-10",
                                      "rewards.terms.foot_clearance.params.height=0.1"])
    term = cfg.rewards.terms["foot_clearance"]
    assert term.weight == -10.0 and term.params == {"height": 0.1}
    assert R.default_terms()["foot_clearance"] == R.RewardTerm(R.foot_clearance, -0.5, {"height": 0.08})
    env = state(command=(0.5, 0.0, 0.0))
    env.foot_vel[:, 0, 0] = 1.0  # the FL foot drags along the ground at 1 m/s: 10 cm under the target
    torch.testing.assert_close(term.func(env, **term.params), torch.full((2,), 0.1**2))
    for bad, words in [("rewards.terms.foot_clearence.weight=-1", "foot_clearance"),
                       ("rewards.terms.foot_clearance.params.hieght=0.1", "params has height"),
                       ("rewards.terms.foot_clearance.func=x", "set its weight or params"),
                       ("rewards.terms.foot_clearance.weight=big", "expected a number")]:
        with pytest.raises(ConfigError, match=words):
            apply_overrides(TaskCfg(), [bad])


def _recording(terms: dict[str, R.RewardTerm], seen: dict[str, torch.Tensor]) -> dict[str, R.RewardTerm]:
    """The same terms, each storing its raw value of the current step in `seen`."""
    def wrap(name, func):
        def recorded(env, **params):
            seen[name] = func(env, **params)
            return seen[name]
        return recorded
    return {name: R.RewardTerm(wrap(name, t.func), t.weight, t.params) for name, t in terms.items()}


def test_step_reward_is_the_weighted_sum_times_dt_clipped_at_zero_and_every_episode_sum_is_logged():
    cfg = task_cfg(4, episode_length=0.2)
    weights = {name: t.weight for name, t in cfg.rewards.terms.items()}
    seen: dict[str, torch.Tensor] = {}
    cfg.rewards.terms = _recording(cfg.rewards.terms, seen)
    env = FaultLocomotionEnv(cfg)
    logs, totals, outweighed = [], torch.zeros(4), torch.zeros(4)
    for a in random_actions(10, 4):
        _, rewards, dones, extras = env.step(a)
        expected = sum(seen[name] * weights[name] * env.dt for name in weights)
        torch.testing.assert_close(rewards, expected.clamp(min=0), rtol=1e-5, atol=1e-7)
        totals += expected  # the episode sums are of the terms, unclipped
        outweighed += expected < 0
        if dones.any():
            logs.append(extras["log"])
    assert len(logs) == 1  # all four episodes time out together after 10 steps
    log = logs[0]
    assert {f"Episode_Reward/{name}" for name in weights} <= set(log)
    logged = sum(float(log[f"Episode_Reward/{name}"]) for name in weights)
    # the log is per second of a full episode, averaged over the finished envs
    assert logged == pytest.approx(float(totals.mean()) / cfg.episode_length, rel=1e-4)
    # the share of each episode's steps whose penalties outweighed the rest, averaged over the envs
    assert 0 < float(log["Episode/outweighed_share"]) == pytest.approx(float(outweighed.mean()) / 10)
