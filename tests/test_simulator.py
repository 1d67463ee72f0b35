"""The batched CPU simulator: the PD law, torque scaling, determinism, resets and instability."""

import numpy as np
import pytest
import torch

from legged_fault.envs.robot import RobotCfg
from legged_fault.envs.simulator import PhysicsRandomizationCfg, make_simulator
from tests.conftest import small_cfg

STANDING_HEIGHT = 0.283  # m, after 5 s at the default pose under Kp 28.5 / Kd 0.72 on flat ground (0.280 at 20 s)
GRAVITY = 9.81


def default_targets(sim) -> torch.Tensor:
    return torch.tensor(sim.cfg.robot.default_joint_pos, dtype=torch.float64).expand(sim.num_envs, 12)


def random_targets(sim, steps: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return default_targets(sim) + 0.25 * (2 * torch.rand(steps, sim.num_envs, 12, generator=g, dtype=torch.float64) - 1)


def test_zero_action_stands_at_steady_height():
    sim = make_simulator(small_cfg(2))
    heights = []
    for _ in range(250):  # 5 s
        sim.step(default_targets(sim))
        heights.append(sim.base_pos[:, 2].clone())
    late = torch.stack(heights[-25:])
    # settled: the soft contacts of the pyramidal cone let the feet creep apart, the trunk
    # sinking by under 1 mm/s (docs/simulator.md, "Contact settings")
    assert (late[0] - late[-1]).abs().max() < 1e-3 * 0.5
    assert late.mean().item() == pytest.approx(STANDING_HEIGHT, abs=2e-3)
    # the feet carry the robot's weight
    assert sim.foot_force.sum(1).numpy() == pytest.approx(12.743 * GRAVITY, rel=0.02)


def _pd(sim, q_des, qpos, qvel):
    cfg = sim.cfg.robot
    tau = cfg.kp * (q_des - qpos[:, 7:]) - cfg.kd * qvel[:, 6:]
    limit = torch.tensor(cfg.torque_limits, dtype=torch.float64)
    return torch.maximum(torch.minimum(tau, limit), -limit)


def test_pd_law_tracks_a_step_and_respects_limits(held_robot):
    sim = make_simulator(small_cfg(2, decimation=1, robot=held_robot))
    target = default_targets(sim) + torch.tensor([0.3, 1.0, -0.8] * 4, dtype=torch.float64)
    saturated = False
    for _ in range(200):  # 1 s at 200 Hz
        qpos, qvel = sim.qpos.clone(), sim.qvel.clone()
        sim.step(target)
        expected = _pd(sim, target, qpos, qvel)
        torch.testing.assert_close(sim.joint_torque, expected, rtol=1e-12, atol=1e-12)
        limit = torch.tensor(sim.cfg.robot.torque_limits, dtype=torch.float64)
        assert (sim.joint_torque.abs() <= limit + 1e-12).all()
        saturated |= bool((sim.joint_torque.abs() >= limit - 1e-9).any())
    assert saturated  # the 1 rad thigh step asks 28.5 N m of a 23.7 N m motor
    # held in the air, only the legs' weight loads the PD: it settles within 0.05 rad
    assert (sim.joint_pos - target).abs().max() < 0.05
    assert sim.joint_vel.abs().max() < 1e-2


def test_torque_scale_multiplies_the_clipped_torque(held_robot):
    sim = make_simulator(small_cfg(3, decimation=1, robot=held_robot))
    scale = torch.ones(3, 12, dtype=torch.float64)
    scale[1], scale[2] = 0.37, 0.0
    sim.set_torque_scale(torch.arange(3), scale)
    target = default_targets(sim) + 1.0  # far: most joints saturate, so the clip comes first
    sim.step(target)  # all three start from the same state: the first step compares like with like
    torque = sim.joint_torque
    assert (torque[0].abs() == torch.tensor(sim.cfg.robot.torque_limits, dtype=torch.float64)).any()
    torch.testing.assert_close(torque[1], 0.37 * torque[0], rtol=1e-14, atol=0)
    assert (torque[2] == 0).all()


def test_target_bounds_clip_q_des(held_robot):
    sim = make_simulator(small_cfg(1, robot=held_robot))
    q_cen = torch.tensor(sim.cfg.robot.default_joint_pos, dtype=torch.float64)[None]
    sim.set_target_bounds(torch.tensor([0]), q_cen - 0.05, q_cen + 0.05)
    for _ in range(50):
        sim.step(default_targets(sim) + 1.0)
    # q_des was clipped to q_cen + 0.05: the joints settle near there, not 1 rad away
    assert ((sim.joint_pos - q_cen).abs() < 0.1).all()


def test_two_threads_bit_identical_to_one():
    rand = PhysicsRandomizationCfg(foot_friction=(0.4, 1.2), added_trunk_mass=(-1, 2), kp_factor=(0.9, 1.1))
    runs = []
    for threads in (1, 2):
        sim = make_simulator(small_cfg(16, threads=threads, randomization=rand))
        for q in random_targets(sim, 40):
            sim.step(q)
        runs.append(sim.qpos.clone())
    assert torch.equal(runs[0], runs[1])


def test_reset_of_some_envs_leaves_the_others_bit_identical():
    sims = [make_simulator(small_cfg(8)) for _ in range(2)]
    targets = random_targets(sims[0], 30)
    reset_ids = torch.tensor([1, 5])
    for t, q in enumerate(targets):
        for k, sim in enumerate(sims):
            if k == 1 and t == 10:
                qpos, qvel = sim.standing_state(2)
                qpos[:, 0] = 3.0
                sim.reset(reset_ids, qpos, qvel)
            sim.step(q)
    others = torch.tensor([0, 2, 3, 4, 6, 7])
    assert torch.equal(sims[0].qpos[others], sims[1].qpos[others])
    assert (sims[1].qpos[reset_ids, 0] > 2.5).all()  # the reset envs really moved


def test_destabilised_env_is_reported_and_the_rest_step_on():
    sims = [make_simulator(small_cfg(4)) for _ in range(2)]
    qpos, qvel = sims[1].standing_state(1)
    qvel[0, 6:] = 1e9  # an exploding joint
    sims[1].reset(torch.tensor([2]), qpos, qvel)
    unstable = sims[1].step(default_targets(sims[1]))
    sims[0].step(default_targets(sims[0]))
    assert unstable.tolist() == [False, False, True, False]
    for _ in range(5):
        assert not sims[1].step(default_targets(sims[1]))[[0, 1, 3]].any()
        sims[0].step(default_targets(sims[0]))
    assert torch.equal(sims[0].qpos[[0, 1, 3]], sims[1].qpos[[0, 1, 3]])


def test_physical_variation_changes_the_physics():
    rand = PhysicsRandomizationCfg(added_trunk_mass=(-1.0, 2.0), foot_friction=(0.3, 1.2))
    sim = make_simulator(small_cfg(6, randomization=rand))
    mass = sim.batch.expand("body_mass").sum(axis=1)
    assert ((mass > 12.743 - 1.0 - 1e-9) & (mass < 12.743 + 2.0 + 1e-9)).all() and np.ptp(mass) > 0.1
    friction = sim.batch.expand("geom_friction")[:, sim._foot_geoms, 0]
    assert ((friction >= 0.3) & (friction <= 1.2)).all() and np.ptp(friction) > 0.05
    for _ in range(100):
        sim.step(default_targets(sim))
    # each robot's feet carry its own weight
    np.testing.assert_allclose(sim.foot_force.sum(1).numpy(), mass * GRAVITY, rtol=0.02)


def test_push_force_changes_momentum_as_f_t_over_m():
    sim = make_simulator(small_cfg(2, robot=RobotCfg(spawn_height=3.0)))  # in free fall: no contacts
    force = torch.tensor([[60.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    sim.set_push_force(force)
    for _ in range(5):  # 0.1 s
        sim.step(default_targets(sim))
    total_mass = 12.743
    assert sim.base_lin_vel_world[0, 0].item() == pytest.approx(60.0 * 0.1 / total_mass, rel=0.03)
    assert abs(sim.base_lin_vel_world[1, 0].item()) < 1e-3
