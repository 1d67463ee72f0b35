"""The task env as an rsl-rl VecEnv: observation groups, history, fresh tensors, terminal
observations, resets, the standing-robot constants, pushes and determinism."""

import pytest
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from legged_fault.envs.disturbances import PushCfg
from legged_fault.envs.faults import FaultCfg
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg
from legged_fault.envs.observations import ObservationCfg
from legged_fault.envs.robot import RobotCfg
from legged_fault.envs.terrain import TerrainCfg
from tests.task_helpers import random_actions, task_cfg, turn_over

GROUPS = {"policy": 45, "history": 6 * 45, "privileged": 45 + 3 + 12 + 3 + 17 * 11, "base_lin_vel": 3, "fault": 12}
GRAVITY = slice(3, 6)  # projected gravity in o_t


def _step_groups(env, actions):
    obs, rewards, dones, extras = env.step(actions)
    assert isinstance(obs, TensorDict) and obs.batch_size == torch.Size([env.num_envs])
    return obs, rewards, dones, extras


def test_groups_and_shapes():
    env = FaultLocomotionEnv(task_cfg(4, pushes=PushCfg()))
    assert isinstance(env, VecEnv) and env.num_envs == 4 and env.num_actions == 12
    assert env.max_episode_length == 1000  # 20 s at 50 Hz
    for obs in (env.get_observations(), _step_groups(env, torch.zeros(4, 12))[0]):
        assert {k: v.shape[1] for k, v in obs.items()} == GROUPS
        assert all(v.dtype == torch.float32 and v.shape[0] == 4 for v in obs.values())
    obs, rewards, dones, extras = env.step(torch.zeros(4, 12))
    assert rewards.shape == (4,) and dones.shape == (4,) and extras["time_outs"].shape == (4,)
    assert extras["terminal_obs"].shape == (4, 45)
    # privileged = clean o_t, then v_t (x2), f_t, d_t (x0.01) and the height scan
    assert torch.allclose(obs["privileged"][:, 45:48], 2.0 * obs["base_lin_vel"])
    assert torch.equal(obs["privileged"][:, 48:60], obs["fault"])


def test_history_is_newest_first_and_filled_at_reset():
    env = FaultLocomotionEnv(task_cfg(4))
    first = env.get_observations()
    # after a reset every frame is the first observation
    assert torch.equal(first["history"], first["policy"].repeat(1, 6))
    frames = [first["policy"]]
    for a in random_actions(7, 4):
        obs, *_ = env.step(a)
        frames.insert(0, obs["policy"])
        assert torch.equal(obs["history"][:, :45], obs["policy"])
        assert torch.equal(obs["history"][:, 45:90], frames[1])
    assert torch.equal(obs["history"], torch.cat(frames[:6], 1))  # o_t, o_{t-1}, ..., o_{t-5}


def test_history_length_is_configurable():
    env = FaultLocomotionEnv(task_cfg(2, observations=ObservationCfg(history_length=4)))
    obs, *_ = env.step(torch.zeros(2, 12))
    assert obs["history"].shape == (2, 4 * 45)


def test_policy_obs_terms_are_scaled_as_designed_and_noise_is_on_by_default():
    assert TaskCfg().observations.noise
    cfg = task_cfg(2)
    cfg.observations.noise = False
    env = FaultLocomotionEnv(cfg)
    env.commands.fix((0.5, -0.4, 0.8))
    env.reset_envs(torch.arange(2))
    a = random_actions(1, 2)[0]
    obs, *_ = env.step(a)
    o = obs["policy"]
    torch.testing.assert_close(o[:, 0:3], 0.25 * env.base_ang_vel)
    torch.testing.assert_close(o[:, 3:6], env.projected_gravity)
    torch.testing.assert_close(o[:, 6:9], torch.tensor([[1.0, -0.8, 0.2]] * 2))
    torch.testing.assert_close(o[:, 9:21], env.joint_pos - env.default_joint_pos)
    torch.testing.assert_close(o[:, 21:33], 0.05 * env.joint_vel)
    torch.testing.assert_close(o[:, 33:45], a)
    # with noise, the policy sees o_t + noise within the documented bounds; the critic's copy is clean
    noisy = FaultLocomotionEnv(task_cfg(2))
    noisy.commands.fix((0.5, -0.4, 0.8))
    obs, *_ = noisy.step(a)
    clean = obs["privileged"][:, :45]
    bound = torch.cat([torch.full((3,), 0.2 * 0.25), torch.full((3,), 0.05), torch.zeros(3),
                       torch.full((12,), 0.01), torch.full((12,), 1.5 * 0.05), torch.zeros(12)])
    diff = (obs["policy"] - clean).abs()
    assert (diff <= bound + 1e-6).all() and (diff[:, bound > 0] > 0).all()


def test_returned_tensors_are_fresh_every_step():
    env = FaultLocomotionEnv(task_cfg(6, episode_length=0.1))  # resets inside step every 5 steps
    kept = []
    for t, a in enumerate(random_actions(12, 6)):
        obs, rewards, dones, extras = env.step(a)
        kept.append(({k: v for k, v in obs.items()}, {k: v.clone() for k, v in obs.items()},
                     rewards, rewards.clone(), extras["terminal_obs"], extras["terminal_obs"].clone()))
        if t == 7:
            env.reset_envs(torch.tensor([1, 4]))  # a reset outside step touches no returned tensor either
    for groups, copies, rewards, reward_copy, terminal, terminal_copy in kept:
        for key in groups:
            assert torch.equal(groups[key], copies[key]), key
        assert torch.equal(rewards, reward_copy) and torch.equal(terminal, terminal_copy)


def test_terminal_obs_shows_the_end_state_while_obs_is_the_fresh_spawn():
    env = FaultLocomotionEnv(task_cfg(4))
    env.step(torch.zeros(4, 12))
    turn_over(env, 2)
    obs, _, dones, extras = env.step(torch.zeros(4, 12))
    assert dones.tolist() == [0, 0, 1, 0] and not extras["time_outs"].any()
    terminal = extras["terminal_obs"]
    assert terminal[2, GRAVITY][2] > 0.9  # it ended upside down: gravity points up in the body frame
    assert obs["policy"][2, GRAVITY][2] < -0.9  # and starts again upright
    assert torch.equal(obs["history"][2], obs["policy"][2].repeat(6))
    keep = [0, 1, 3]
    assert torch.equal(terminal[keep], obs["policy"][keep])
    assert "log" in extras and extras["log"]["Env/unstable_resets"] == 0


def test_unstable_envs_are_reset_counted_and_logged():
    env = FaultLocomotionEnv(task_cfg(4))
    env.step(torch.zeros(4, 12))
    qpos, qvel = env.sim.standing_state(1)
    qvel[0, 6:] = 1e9  # an exploding joint
    env.sim.reset(torch.tensor([1]), qpos, qvel)
    obs, rewards, dones, extras = env.step(torch.zeros(4, 12))
    assert dones.tolist() == [0, 1, 0, 0]
    assert extras["log"]["Env/unstable_resets"] == 1
    assert torch.isfinite(rewards).all() and all(torch.isfinite(v).all() for v in obs.values())
    assert env.sim.qvel[1].abs().max() < 1.0  # a fresh spawn


def test_timeouts_are_flagged_as_time_outs():
    env = FaultLocomotionEnv(task_cfg(3, episode_length=0.1))
    for t in range(5):
        _, _, dones, extras = env.step(torch.zeros(3, 12))
        expected = t == 4
        assert dones.bool().tolist() == [expected] * 3 and extras["time_outs"].tolist() == [expected] * 3
    assert (env.episode_length_buf == 0).all()
    log = extras["log"]
    for key in ("Curriculum/terrain_level", "Curriculum/fault_q_range", "Curriculum/fault_k_low",
                "Curriculum/fault_success", "Faults/faulty_fraction", "Env/unstable_resets"):
        assert key in log


def first_time_outs(env, steps: int) -> list[list[int]]:
    """For each robot, the steps (from 1) at which it timed out."""
    out = [[] for _ in range(env.num_envs)]
    for t in range(1, steps + 1):
        _, _, dones, extras = env.step(torch.zeros(env.num_envs, 12))
        assert torch.equal(dones.bool(), extras["time_outs"])  # standing robots only time out
        for i in extras["time_outs"].nonzero().flatten().tolist():
            out[i].append(t)
    return out


def test_a_resume_keeps_the_time_outs_spread_as_the_stopped_run_had_them():
    cfg = task_cfg(6, episode_length=0.2, faults=FaultCfg(fault_probability=1.0))  # 10 steps an episode
    stopped = FaultLocomotionEnv(cfg)
    for t in range(6):
        if t == 3:
            stopped.reset_envs(torch.tensor([3, 4, 5]))
        stopped.step(torch.zeros(6, 12))
    state = stopped.state_dict()
    assert state["episode_steps"].tolist() == [6, 6, 6, 3, 3, 3]
    resumed = FaultLocomotionEnv(cfg)
    resumed.load_state_dict(state)
    failure = resumed.faults.curriculum
    episodes, falls = failure.episodes.sum(), failure.falls.sum()  # the stopped run's (its reset was a fall)
    # each first episode ends when the stopped one would have, the next after a full episode
    assert first_time_outs(resumed, 17) == [[4, 14]] * 3 + [[7, 17]] * 3
    assert failure.episodes.sum() >= episodes + 6 and failure.falls.sum() == falls  # a shortened one is no fall
    del state["episode_steps"]  # a checkpoint written before the env saved it: a uniform draw
    older = FaultLocomotionEnv(cfg)
    older.load_state_dict(state)
    ends = [times[0] for times in first_time_outs(older, 10)]
    assert all(1 <= t <= 10 for t in ends) and len(set(ends)) > 1


def test_logged_tracking_error_is_the_episode_mean_not_the_last_step():
    env = FaultLocomotionEnv(task_cfg(3, episode_length=0.2, auto_reset=False))  # the end state stays readable
    env.commands.fix((1.0, 0.5, 0.0))
    errors = []
    for a in random_actions(10, 3):  # the robots stumble about: the error differs from step to step
        _, _, dones, _ = env.step(a)
        errors.append((env.commands.command[:, :2] - env.base_lin_vel[:, :2]).norm(dim=1))
    assert dones.all()
    per_step = torch.stack(errors)  # (10, 3): all three episodes time out after the 10th step
    logged = float(env.reset_envs(torch.arange(3))["Episode/lin_vel_error"])
    assert logged == pytest.approx(float(per_step.mean()), rel=1e-5)
    assert abs(logged - float(per_step[-1].mean())) > 1e-3


def test_without_auto_reset_done_envs_are_left_alone():
    cfg = task_cfg(4, episode_length=0.1, auto_reset=False)
    env = FaultLocomotionEnv(cfg)
    for _ in range(5):
        obs, _, dones, extras = env.step(torch.zeros(4, 12))
    assert dones.all() and "log" not in extras
    assert (env.episode_length_buf == 5).all()
    # the returned observation is the end state, with the end state first in the history
    assert torch.equal(extras["terminal_obs"], obs["policy"])
    assert torch.equal(obs["history"][:, :45], obs["policy"])
    before = obs["policy"].clone()
    env.reset_envs(torch.tensor([0, 2]))
    fresh = env.get_observations()
    assert (env.episode_length_buf == torch.tensor([0, 5, 0, 5])).all()
    assert torch.equal(fresh["policy"][[1, 3]], before[[1, 3]])  # the others keep theirs, noise and all
    assert torch.equal(fresh["history"][[0, 2]], fresh["policy"][[0, 2]].repeat(1, 6))
    assert torch.equal(fresh["history"][[1, 3], :45], before[[1, 3]])


def test_standing_height_and_foot_height_match_the_task_constants():
    """Zero action on flat ground, no faults, no pushes, no noise: after 5 s the robot has settled."""
    cfg = task_cfg(2, faults=FaultCfg(fault_probability=0.0))
    cfg.observations.noise = False
    env = FaultLocomotionEnv(cfg)
    heights, feet = [], []
    for t in range(250):
        _, _, dones, _ = env.step(torch.zeros(2, 12))
        assert not dones.any()
        if t >= 225:
            heights.append(env.base_height.clone())
            feet.append(env.foot_pos_body[..., 2].mean(1))  # the one constant stands for all four feet
    assert torch.stack(heights).mean().item() == pytest.approx(cfg.base_height_target, abs=5e-3)
    assert torch.stack(feet).mean().item() == pytest.approx(cfg.standing_foot_z, abs=5e-3)


def test_push_force_reaches_the_simulator_and_accelerates_the_trunk():
    # in free fall (3 m up, no contacts) the push alone changes the horizontal momentum
    pushes = PushCfg(max_force=60.0, duration=0.2, interval=(0.1, 0.1))
    cfg = task_cfg(4, pushes=pushes, robot=RobotCfg(spawn_height=3.0))
    env = FaultLocomotionEnv(cfg)
    xfrc = env.sim.batch.bind("xfrc_applied")
    trunk = env.sim.model.body("trunk").id
    mass = float(env.sim.model.body_subtreemass[trunk])
    v_start = env.sim.qvel[:, :2].clone()
    impulse = torch.zeros(4, 2, dtype=torch.float64)
    pushed_steps = 0
    for _ in range(20):
        obs, _, dones, _ = env.step(torch.zeros(4, 12))
        assert not dones.any()
        applied = torch.from_numpy(xfrc[:, trunk, :3].copy()).float()  # the force during this step
        d_t = obs["privileged"][:, 60:63] / 0.01
        torch.testing.assert_close(d_t, applied, rtol=1e-5, atol=1e-4)
        assert torch.equal(applied, env.pushes.force) and (applied[:, 2] == 0).all()
        impulse += applied[:, :2].double() * env.dt
        pushed_steps += int((applied.norm(dim=1) > 1.0).sum())
    assert pushed_steps >= 4 * 9  # every env was pushed for about 0.2 s
    # the trunk's velocity change is the impulse over the robot's mass (the legs' relative motion
    # makes the trunk's velocity differ from the centre of mass's by a few mm/s)
    dv = env.sim.qvel[:, :2] - v_start
    torch.testing.assert_close(dv, impulse / mass, rtol=0.03, atol=5e-3)
    assert (impulse.norm(dim=1) / mass > 0.05).all()
    assert float(env.pushes.force.norm(dim=1).max()) <= 60.0


def test_pushes_default_to_up_to_60_n_for_0_2_s_every_4_to_8_s():
    p = TaskCfg().pushes
    assert (p.enabled, p.max_force, p.duration, p.interval) == (True, 60.0, 0.2, (4.0, 8.0))


def test_same_seed_same_rollout_and_another_seed_differs():
    def run(seed: int) -> list[torch.Tensor]:
        cfg = task_cfg(8, nominal=False, seed=seed, pushes=PushCfg(interval=(0.2, 0.4)), episode_length=0.5)
        env = FaultLocomotionEnv(cfg)
        out = []
        for a in random_actions(40, 8):
            obs, rewards, dones, _ = env.step(a)
            out += [obs["privileged"], obs["policy"], rewards, dones, env.sim.qpos.clone()]
        return out

    first, again, other = run(3), run(3), run(4)
    assert all(torch.equal(a, b) for a, b in zip(first, again))
    assert not torch.equal(first[-1], other[-1])


def test_rough_terrain_gives_a_height_scan_and_a_terrain_level_log():
    cfg = task_cfg(4, terrain=TerrainCfg(preset="rough", num_columns=2, num_levels=2, tile_size=4.0,
                                         platform_size=1.0, border=1.0), episode_length=0.1)
    env = FaultLocomotionEnv(cfg)
    for _ in range(5):
        obs, _, _, extras = env.step(torch.zeros(4, 12))
    scan = obs["privileged"][:, 63:]
    assert scan.shape == (4, 187) and scan.abs().max() <= 1.0 and scan.std() > 0
    assert "Curriculum/terrain_level" in extras["log"]


def test_task_kinematics_match_mujoco_and_the_scan_reads_the_terrain_under_the_turned_grid():
    """Body-frame velocity, gravity and feet against MuJoCo's own rotation; the scan against a direct
    lookup of the sample nearest every point of the yaw-turned 17 x 11 grid around the trunk."""
    import mujoco
    import numpy as np

    cfg = task_cfg(6, terrain=TerrainCfg(preset="rough", num_columns=2, num_levels=2, tile_size=4.0,
                                         platform_size=1.0, border=1.0), episode_length=5.0)
    env = FaultLocomotionEnv(cfg)
    for a in random_actions(8, 6):
        obs, *_ = env.step(a)
    qpos, qvel = env.sim.qpos.numpy(), env.sim.qvel.numpy()
    foot_pos = env.sim.foot_pos.numpy()
    points = env.scan_points.double().numpy()
    expected_scan = []
    for i in range(6):
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, qpos[i, 3:7])
        rot = rot.reshape(3, 3)
        np.testing.assert_allclose(env.base_lin_vel[i].numpy(), rot.T @ qvel[i, :3], atol=1e-5)
        np.testing.assert_allclose(env.projected_gravity[i].numpy(), rot.T @ [0, 0, -1], atol=1e-6)
        np.testing.assert_allclose(env.foot_pos_body[i].numpy(), (foot_pos[i] - qpos[i, :3]) @ rot, atol=1e-5)
        heading = np.arctan2(rot[1, 0], rot[0, 0])
        c, s = np.cos(heading), np.sin(heading)
        x = qpos[i, 0] + c * points[:, 0] - s * points[:, 1]
        y = qpos[i, 1] + s * points[:, 0] + c * points[:, 1]
        col = np.round((x - env.terrain.origin[0]) / env.terrain.horizontal_scale).astype(int)
        row = np.round((y - env.terrain.origin[1]) / env.terrain.horizontal_scale).astype(int)
        ground = env.terrain.heights[row, col]
        expected_scan.append(np.clip(5.0 * (qpos[i, 2] - cfg.base_height_target - ground), -1.0, 1.0))
    scan = obs["privileged"][:, 63:].numpy()
    assert np.std(expected_scan) > 0.01  # the rough ground shows in the scan
    np.testing.assert_allclose(scan, np.array(expected_scan), atol=1e-4)


def test_reset_after_steps_under_inference_mode_works_outside_it():
    """rsl-rl collects under torch.inference_mode(); a user may then reset (and step) the same env
    outside it, as an evaluation after training does."""
    env = FaultLocomotionEnv(task_cfg(3))
    with torch.inference_mode():
        for a in random_actions(5, 3):
            env.step(a)
    env.reset_envs(torch.tensor([1]))
    obs = env.get_observations()
    assert torch.equal(obs["history"][1], obs["policy"][1].repeat(6))  # the new episode's first frame
    obs, *_ = env.step(torch.zeros(3, 12))
    assert obs["policy"].isfinite().all()


KNEEL = torch.tensor([0.0, 0.0, -2.7] * 4)  # thighs straight down, calves folded up: the knees carry the robot


def kneel(env: FaultLocomotionEnv) -> torch.Tensor:
    """Put every robot on its four knees (trunk 0.24 m up, clear of the ground); the actions holding it."""
    qpos, qvel = env.sim.standing_state(env.num_envs)
    qpos[:, 2], qpos[:, 7:] = 0.213 + 0.028, KNEEL.double()
    env.sim.reset(torch.arange(env.num_envs), qpos, qvel)
    return ((KNEEL - env.default_joint_pos) / env.cfg.action_scale).expand(env.num_envs, 12)


@pytest.mark.parametrize("knee_contact", [True, False])
def test_a_knee_on_the_ground_ends_the_episode_only_with_knee_contact(knee_contact):
    cfg = task_cfg(2, faults=FaultCfg(fault_probability=0.0))
    cfg.terminations.knee_contact = knee_contact
    cfg.rewards.terms["knee_collision"].weight = -1.0
    env = FaultLocomotionEnv(cfg)
    hold = kneel(env)
    _, rewards, dones, extras = env.step(hold)
    assert (env.body_contact_force[:, 1:] > 1.0).all() and not (env.body_contact_force[:, 0] > 1.0).any()
    assert dones.tolist() == ([1, 1] if knee_contact else [0, 0])
    if knee_contact:  # both healthy episodes ended by a knee, none by the trunk or a tilt
        log = extras["log"]
        causes = [float(log[f"Terminations/{cause}_healthy"]) for cause in ("knee", "trunk", "tilt")]
        assert causes == [1.0, 0.0, 0.0] and "Terminations/knee_locked" not in log
    else:
        for _ in range(10):  # it stays down on its knees, charged for each of them every step
            _, _, dones, _ = env.step(hold)
            assert not dones.any()
        index = env.reward_names.index("knee_collision")
        torch.testing.assert_close(env.episode_sums[:, index], torch.full((2,), -4.0 * env.dt * 11))
