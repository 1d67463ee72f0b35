"""Joint faults (paper section II-B) in the task env: the physics of locked joints and weakened
motors, the fault vector f_t with and without an onset, multi-joint faults, the failure
curriculum, and bad fault specs."""

from types import SimpleNamespace

import pytest
import torch

from legged_fault.config import ConfigError, apply_overrides
from legged_fault.envs.commands import parse_command
from legged_fault.envs.faults import FALL_DECAY, FailureCurriculum, FaultCfg, JointFaults, parse_scenario
from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TerminationCfg
from legged_fault.envs.robot import JOINT_NAMES
from tests.task_helpers import force, hold_in_air, random_actions, task_cfg

Q_THR = 0.05  # rad, the paper's lock threshold (FaultCfg.lock_threshold)
FR_CALF, RR_THIGH, FL_CALF, RL_HIP = (JOINT_NAMES.index(n) for n in ("FR_calf", "RR_thigh", "FL_calf", "RL_hip"))
# The PD (Kp 28.5) holds a locked joint against the inertial torques of its swinging leg
# (about 1.5 N m under random actions in the air): it deflects up to ~0.055 rad beyond q_cen +- q_thr.
PD_SLACK = 0.07  # rad


def test_fault_vector_follows_the_paper_joint_order():
    assert JOINT_NAMES[5] == "FR_calf"  # the paper's 1-based i = 6
    env = FaultLocomotionEnv(task_cfg(2))
    force(env, ["FR_calf:locked", "RR_thigh:weakened:0.2"])
    expected = torch.zeros(2, 12)
    expected[:, [FR_CALF, RR_THIGH]] = 1.0
    obs = env.get_observations()
    assert torch.equal(obs["fault"], expected)
    assert torch.equal(obs["privileged"][:, 48:60], expected)  # after o_t (45) and v_t (3)


def test_locked_joint_stays_near_q_cen_while_healthy_joints_swing(held_robot):
    env = FaultLocomotionEnv(task_cfg(4, robot=held_robot))
    force(env, ["FR_calf:locked:-1.2", "RL_hip:locked"])
    hold_in_air(env)
    q_cen = env.faults.q_cen[0, [FR_CALF, RL_HIP]]
    assert q_cen.tolist() == pytest.approx([-1.2, env.default_joint_pos[RL_HIP].item()])
    locked = [FR_CALF, RL_HIP]
    healthy = [j for j in range(12) if j not in locked]
    angles = []
    for t, a in enumerate(random_actions(150, 4)):  # 3 s
        env.step(a)
        # the simulator holds q_des over the step's substeps: every substep's q_des is this one
        target = env.sim.joint_targets[:, locked].float()
        assert ((target - q_cen).abs() <= Q_THR + 1e-6).all(), t
        if t >= 25:  # after the move from the default -1.5 rad to q_cen = -1.2
            angles.append(env.joint_pos.clone())
    angles = torch.stack(angles)
    assert ((angles[..., locked] - q_cen).abs() <= Q_THR + PD_SLACK).all()
    swing = angles.amax(0) - angles.amin(0)  # (N, 12) range of motion of each joint
    assert (swing[:, locked] < 2 * (Q_THR + PD_SLACK)).all()
    assert (swing[:, healthy] > 0.3).all()  # a healthy joint follows q_des over +-0.25 rad and more
    assert swing[:, healthy].min() > 2 * swing[:, locked].max()


def test_pd_law_with_faults_substep_by_substep(held_robot):
    """Every substep: tau = k_tau * clip(Kp (q_des' - q) - Kd qdot), q_des' = the lock's clip of q_des."""
    env = FaultLocomotionEnv(task_cfg(3, robot=held_robot, decimation=1))
    force(env, ["RR_thigh:weakened:0.3", "FL_calf:weakened:0.0", "FR_calf:locked"])
    hold_in_air(env)
    robot = env.cfg.sim.robot
    limit = torch.tensor(robot.torque_limits, dtype=torch.float64)
    k_tau = torch.ones(12, dtype=torch.float64)
    k_tau[RR_THIGH], k_tau[FL_CALF] = env.faults.k_tau[0, RR_THIGH].item(), 0.0
    assert k_tau[RR_THIGH].item() == pytest.approx(0.3)
    q_cen = env.faults.q_cen[:, FR_CALF].double()
    saturated = False
    for a in random_actions(100, 3, seed=1) * 3:  # large actions: the clip matters
        qpos, qvel = env.sim.qpos.clone(), env.sim.qvel.clone()
        env.step(a)
        q_des = (env.default_joint_pos + env.cfg.action_scale * a).double()
        targets = env.sim.joint_targets
        clipped = torch.minimum(torch.maximum(q_des[:, FR_CALF], q_cen - Q_THR), q_cen + Q_THR)
        torch.testing.assert_close(targets[:, FR_CALF], clipped, rtol=0, atol=1e-6)
        others = [j for j in range(12) if j != FR_CALF]
        torch.testing.assert_close(targets[:, others], q_des[:, others], rtol=0, atol=1e-6)
        pd = robot.kp * (targets - qpos[:, 7:]) - robot.kd * qvel[:, 6:]
        clip_pd = torch.maximum(torch.minimum(pd, limit), -limit)
        torch.testing.assert_close(env.sim.joint_torque, k_tau * clip_pd, rtol=1e-10, atol=1e-10)
        assert (env.sim.joint_torque[:, FL_CALF] == 0).all()  # k_tau = 0: no torque at all
        saturated |= bool((pd[:, RR_THIGH].abs() > limit[RR_THIGH]).any())
    assert saturated  # the weakened joint hit its limit: the scale came after the clip


def test_fault_sets_in_at_its_onset_and_hold_locks_the_angle_of_then(held_robot):
    onset = 0.3
    env = FaultLocomotionEnv(task_cfg(2, robot=held_robot))
    force(env, ["FR_calf:locked:hold", "RR_thigh:weakened:0.1"], onset=onset)
    hold_in_air(env)
    injected = torch.zeros(2, 12)
    injected[:, [FR_CALF, RR_THIGH]] = 1.0
    actions = random_actions(40, 2, seed=2)
    flipped_at = None
    for t, a in enumerate(actions):
        obs, *_ = env.step(a)
        if flipped_at is None and obs["fault"].any():
            flipped_at = t
            q_hold = env.joint_pos[:, FR_CALF].clone()
            # `hold`: q_cen is the joint's angle when the fault set in, not the default angle
            assert torch.equal(env.faults.q_cen[:, FR_CALF], q_hold)
            assert (q_hold - env.default_joint_pos[FR_CALF]).abs().max() > 0.01
        if flipped_at is None:  # healthy until the onset: q_des unclipped, full torque
            assert torch.equal(obs["fault"], torch.zeros(2, 12))
            q_des = env.default_joint_pos + env.cfg.action_scale * a
            torch.testing.assert_close(env.sim.joint_targets.float(), q_des, rtol=0, atol=1e-6)
        else:
            assert torch.equal(obs["fault"], injected)
            assert torch.equal(obs["privileged"][:, 48:60], injected)
            if t > flipped_at:  # the lock acts from the step after the onset
                assert ((env.sim.joint_targets[:, FR_CALF].float() - q_hold).abs() <= Q_THR + 1e-6).all()
    assert flipped_at is not None
    # f_t flips at the first step whose end passes the onset
    assert onset - 1e-6 <= (flipped_at + 1) * env.dt < onset + env.dt + 1e-6
    # a forced scenario is kept across resets: healthy again until the next onset
    env.reset_envs(torch.tensor([0]))
    assert env.get_observations()["fault"][0].sum() == 0 and env.get_observations()["fault"][1].sum() == 2


def test_several_faulty_joints_at_once():
    cfg = task_cfg(32, faults=FaultCfg(fault_probability=1.0, max_faulty_joints=3))
    env = FaultLocomotionEnv(cfg)
    counts = []
    for _ in range(4):
        env.reset_envs(torch.arange(32))
        f = env.get_observations()["fault"]
        counts.append(f.sum(1))
        assert ((f == 0) | (f == 1)).all()
        # the simulator carries exactly the faults f_t names
        locked = torch.isfinite(torch.as_tensor(env.sim._target_low)).float()
        weakened = (env.sim.torque_scale < 1).float()
        assert torch.equal(locked + weakened, f.double())
    counts = torch.cat(counts)
    assert counts.min() >= 1 and counts.max() <= 3
    assert set(counts.tolist()) == {1.0, 2.0, 3.0}


# --- the failure curriculum ---


def _curriculum(**kw) -> tuple[FailureCurriculum, torch.Tensor, torch.Tensor]:
    env_default = torch.tensor([0.1, 0.8, -1.5] * 4)
    ranges = torch.tensor([[-0.863, 0.863], [-0.686, 4.501], [-2.818, -0.888]] * 4)
    return FailureCurriculum(FaultCfg(**kw), env_default, ranges), env_default, ranges


def _finish(cur: FailureCurriculum, scores: list[float], kind: int = 1, level: int | None = None) -> None:
    """Record finished episodes with these scores, each with one faulty joint (kind 0: healthy),
    drawn at the ranges of `level` (default: the curriculum's present one)."""
    n = len(scores)
    kinds = torch.zeros(n, 12, dtype=torch.long)
    kinds[:, 5] = kind
    drawn = (cur.level if level is None else torch.tensor(level)).expand(n)
    cur.record(kinds, torch.zeros(n, dtype=torch.bool), torch.tensor(scores), drawn)


def test_failure_curriculum_widens_only_past_the_threshold_by_the_stated_steps():
    cur, default, ranges = _curriculum(reward_threshold=0.5)
    assert torch.equal(cur.q_low, default) and torch.equal(cur.q_high, default) and cur.k_low.item() == 0.25
    assert not cur.update()  # no faulty episode has finished yet
    _finish(cur, [0.25, 0.75])  # mean 0.5: at the threshold is not past it
    assert not cur.update()
    assert torch.equal(cur.q_low, default) and cur.k_low.item() == 0.25 and cur.level.item() == 0
    _finish(cur, [0.9, 0.9])  # decayed sums: (1.0 x 0.95 + 1.8) / (2 x 0.95 + 2) = 0.705
    assert cur.success().item() == pytest.approx((1.0 * FALL_DECAY + 1.8) / (2 * FALL_DECAY + 2))
    assert cur.update()
    torch.testing.assert_close(cur.q_low, default - 0.05)
    torch.testing.assert_close(cur.q_high, default + 0.05)
    assert cur.k_low.item() == pytest.approx(0.25 - 0.0125)
    assert cur.success().item() == 0.0 and not cur.update()  # the new ranges wait for episodes of their own
    for _ in range(200):
        _finish(cur, [1.0])
        cur.update()
    # bounded by the joint limits and by 0
    assert torch.equal(cur.q_low, ranges[:, 0]) and torch.equal(cur.q_high, ranges[:, 1])
    assert cur.k_low.item() == 0.0
    assert (cur.q_low <= cur.q_high).all()


def test_failure_curriculum_is_judged_by_faulty_episodes_of_the_present_ranges_only():
    cur, default, _ = _curriculum()
    _finish(cur, [1.0] * 50, kind=0)  # healthy episodes, however good, do not widen it
    assert not cur.update() and cur.success().item() == 0.0
    _finish(cur, [0.9], kind=2)  # a weakened motor counts as a fault
    assert cur.update() and cur.level.item() == 1
    _finish(cur, [1.0] * 50, level=0)  # drawn from the ranges before the widening
    assert not cur.update() and cur.level.item() == 1
    _finish(cur, [0.1, 0.2])  # the present ranges' episodes: falls that forgo most of their reward
    _finish(cur, [1.0] * 50, level=0)
    assert cur.success().item() == pytest.approx(0.15) and not cur.update()
    again, _, _ = _curriculum()
    again.load_state_dict(cur.state_dict())
    assert again.level.item() == 1 and again.success().item() == pytest.approx(cur.success().item())
    # a checkpoint of the retired two-level format (a level per range, a score per judged group):
    # of joint pacing it goes on where it was; of per-kind pacing it scores afresh
    joint = cur.state_dict() | {"level": torch.tensor([1, 1]), "score_sum": cur.score_sum[None],
                                "score_count": cur.score_count[None]}
    again.load_state_dict(joint)
    assert again.level.item() == 1 and again.success().item() == pytest.approx(0.15)
    per_kind = joint | {"score_sum": torch.tensor([0.3, 0.2]), "score_count": torch.tensor([2.0, 2.0])}
    fresh, _, _ = _curriculum()
    fresh.load_state_dict(per_kind)
    assert fresh.level.item() == 1 and fresh.score_count.item() == 0.0
    torch.testing.assert_close(fresh.q_low, cur.q_low)


def test_full_k_range_share_trains_limp_motors_from_the_start_without_judging_the_curriculum():
    n = 4000
    cfg = FaultCfg(fault_probability=1.0, locked_probability=0.0, full_k_range_share=0.25)
    faults = JointFaults(cfg, SimpleNamespace(num_envs=n), torch.zeros(12), torch.tensor([[-1.0, 1.0]] * 12),
                         torch.Generator().manual_seed(0))
    faults.sample(torch.arange(n))
    k = faults.k_tau[faults.kind == 2]
    assert len(k) == n
    full = k < 0.25  # the curriculum starts at k_L = k_max = 0.25: every other motor draws 0.25
    assert abs(full.float().mean().item() - 0.25) < 0.03 and (k[~full] == 0.25).all()
    assert k.min() < 0.01 and abs(k[full].mean().item() - 0.125) < 0.01  # U(0, 0.25)
    # the curriculum's ranges are judged by the others alone
    faults.curriculum.record(faults.kind, torch.zeros(n, dtype=torch.bool), full.float(), faults.drawn_level)
    assert faults.curriculum.score_count.item() == (~full).sum().item()
    assert faults.curriculum.success().item() == 0.0


def test_failure_curriculum_off_samples_the_full_ranges():
    cur, _, ranges = _curriculum(curriculum=False)
    assert torch.equal(cur.q_low, ranges[:, 0]) and torch.equal(cur.q_high, ranges[:, 1])
    _finish(cur, [1.0])
    assert cur.k_low.item() == 0.0 and not cur.update()


def test_env_updates_the_failure_curriculum_at_most_once_per_interval():
    interval = 7
    # episodes of 0.1 s end every 5 steps, out of step with the updates; a zero threshold lets every
    # update widen that has a finished faulty episode drawn since the last widening
    cfg = task_cfg(4, episode_length=0.1, faults=FaultCfg(fault_probability=1.0, update_interval=interval,
                                                           reward_threshold=0.0))
    env = FaultLocomotionEnv(cfg)
    levels = []
    for a in random_actions(23, 4):
        env.step(a)
        levels.append(env.faults.curriculum.level.item())
    changes = [t + 1 for t in range(1, len(levels)) if levels[t] != levels[t - 1]]
    # at 7 on the episodes of steps 0-5; the episodes drawn at step 5 ran at the old ranges, those
    # drawn at step 10 end at 15 and widen at the update of step 21
    assert changes == [7, 21]
    assert levels[-1] == 2
    assert env.faults.curriculum.k_low.item() == pytest.approx(0.25 - 2 * 0.0125)


def test_env_scores_an_episode_by_its_task_reward_over_a_full_episode():
    # a standing robot commanded to stand earns most of the tracking reward at every step, so a
    # 0.1 s episode that times out scores near 1
    cfg = task_cfg(4, episode_length=0.1, faults=FaultCfg(fault_probability=1.0, update_interval=1000))
    env = FaultLocomotionEnv(cfg)
    env.commands.fix((0.0, 0.0, 0.0))
    for _ in range(5):
        env.step(torch.zeros(4, 12))
    assert env.faults.curriculum.score_count.item() == 4
    assert 0.8 < env.faults.curriculum.success().item() <= 1.0


def test_env_never_widens_when_the_threshold_is_not_passed():
    cfg = task_cfg(4, episode_length=0.1, faults=FaultCfg(update_interval=5, reward_threshold=1.0))
    env = FaultLocomotionEnv(cfg)
    for a in random_actions(30, 4):
        env.step(a)
    assert env.faults.curriculum.level.item() == 0
    assert torch.equal(env.faults.curriculum.q_low, env.default_joint_pos)


def _draw_counts(cur: FailureCurriculum, n: int, locked_probability: float) -> torch.Tensor:
    """(12,) how often each joint is the faulty one in n fault draws of the curriculum's weights."""
    cfg = FaultCfg(fault_probability=1.0, locked_probability=locked_probability)
    faults = JointFaults(cfg, SimpleNamespace(num_envs=n), torch.zeros(12),
                         torch.tensor([[-1.0, 1.0]] * 12), torch.Generator().manual_seed(0))
    faults.curriculum = cur
    faults.sample(torch.arange(n))
    assert ((faults.kind != 0).sum(1) == 1).all()
    return (faults.kind != 0).sum(0).float()


def test_the_fall_rates_and_shortfalls_count_each_fault_age_and_resume():
    # 100 locked episodes per joint, 10 of them fall, none of another; the FL calf's score 0.3 of the most
    cur, _, _ = _curriculum()
    kind = torch.zeros(1200, 12, dtype=torch.long)
    kind[torch.arange(1200), torch.arange(1200) % 12] = 1
    fell = torch.arange(1200) < 120
    score = torch.where(torch.arange(1200) % 12 == FL_CALF, 0.3, 0.9)
    cur.record(kind, fell, score, torch.zeros(1200, dtype=torch.long))
    torch.testing.assert_close(cur.fall_rates()[0], torch.full((12,), 11 / 102))
    assert torch.equal(cur.fall_rates()[1], torch.full((12,), 0.5))  # no weakened episodes yet: the prior
    assert cur.shortfalls()[0, FL_CALF].item() == pytest.approx((100 - 30 + 1) / 102, rel=1e-5)  # float32 sums
    assert cur.shortfalls()[0, 0].item() == pytest.approx((100 - 90 + 1) / 102, rel=1e-5)
    cur.update()
    assert cur.episodes[0, 4].item() == pytest.approx(100 * FALL_DECAY)
    assert cur.falls[0, 4].item() == pytest.approx(10 * FALL_DECAY)
    again, _, _ = _curriculum()
    again.load_state_dict(cur.state_dict())
    assert torch.equal(again.falls, cur.falls) and torch.equal(again.episodes, cur.episodes)
    torch.testing.assert_close(again.shortfalls(), cur.shortfalls())


def test_the_draw_picks_each_joint_equally_by_default():
    n = 40_000
    for locked_probability in (1.0, 0.0):
        counts = _draw_counts(_curriculum()[0], n, locked_probability)
        assert ((counts - n / 12).abs() < 4 * (n * (1 / 12) * (11 / 12)) ** 0.5).all()


def test_joint_weights_restrict_the_draw_to_the_named_joints_in_their_ratio():
    cur, _, _ = _curriculum(joint_weights={"FL_calf": 3.0, "FR_calf": 1.0})
    assert cur.cfg.joint_weights == tuple(3.0 if i == FL_CALF else 1.0 if i == FR_CALF else 0.0 for i in range(12))
    n = 40_000
    for locked_probability in (1.0, 0.0):  # locks and weakened motors alike
        counts = _draw_counts(cur, n, locked_probability)
        assert counts.sum().item() == n and counts[FL_CALF] + counts[FR_CALF] == n  # a weight of 0 never fails
        assert abs(counts[FL_CALF].item() - 0.75 * n) < 4 * (n * 0.75 * 0.25) ** 0.5


def test_joint_weights_from_the_command_line_and_bad_ones_in_one_line():
    cfg = apply_overrides(FaultCfg(), ["joint_weights=0,0,1,0,0,0,0,0,0,0,0,0"])
    assert cfg.joint_weights[FL_CALF] == 1.0 and sum(cfg.joint_weights) == 1.0
    for bad, words in [({"FL_knee": 1.0}, ["FL_knee", "FL_calf"]), ((1.0,) * 11, ["12 weights", "FL_hip, FL_thigh"]),
                       ((0.0,) * 12, ["positive sum"]), ((-1.0,) + (1.0,) * 11, [">= 0"])]:
        with pytest.raises(ConfigError) as info:
            FaultCfg(joint_weights=bad)
        assert "\n" not in str(info.value) and all(w in str(info.value) for w in words), str(info.value)
    with pytest.raises(ConfigError, match="max_faulty_joints 2 is more than the 1 joints"):
        FaultCfg(joint_weights={"FL_calf": 1.0}, max_faulty_joints=2)


@pytest.mark.parametrize("max_tilt, falls", [(1.0, False), (1e-4, True)])
def test_env_counts_the_falls_of_faulty_episodes_not_their_time_outs(max_tilt, falls):
    # 0.1 s episodes: a standing robot times out after 5 steps; a tilt limit of 1e-4 rad ends them earlier,
    # as the robot settles (at step 3)
    cfg = task_cfg(8, episode_length=0.1, faults=FaultCfg(fault_probability=1.0),
                   terminations=TerminationCfg(max_tilt=max_tilt))
    env = FaultLocomotionEnv(cfg)
    for _ in range(5):
        env.step(torch.zeros(8, 12))
    cur = env.faults.curriculum
    assert cur.episodes.sum().item() == pytest.approx(8)  # every env ended one faulty episode
    assert cur.falls.sum().item() == pytest.approx(8 if falls else 0)


def test_env_with_one_joint_weighted_locks_only_it_and_logs_its_fall_rate():
    # every episode falls within a few steps (tilt limit 1e-4 rad) with the FL calf locked; the log of
    # the second resets shows the first ones' rate, that joint's alone, not a mean with the eleven
    # joints that cannot fail (each at the prior of one fall in two episodes)
    faults = FaultCfg(fault_probability=1.0, locked_probability=1.0, joint_weights={"FL_calf": 1.0})
    env = FaultLocomotionEnv(task_cfg(8, episode_length=0.1, faults=faults, terminations=TerminationCfg(max_tilt=1e-4)))
    logs = []
    for _ in range(10):
        assert (env.faults.kind[:, FL_CALF] == 1).all() and (env.faults.kind.count_nonzero(1) == 1).all()
        _, _, dones, extras = env.step(torch.zeros(8, 12))
        if dones.any():
            assert dones.all()
            logs.append(extras["log"])
    cur = env.faults.curriculum
    assert len(logs) >= 2
    assert cur.episodes[0, FL_CALF].item() == pytest.approx(8 * len(logs)) == cur.episodes.sum().item()
    assert logs[1]["Faults/fall_rate_locked"].item() == pytest.approx((8 + 1) / (8 + 2))


# --- bad input ---


@pytest.mark.parametrize(
    "spec, words",
    [
        ("FX_calf:locked", ["unknown joint", "FL_hip", "RR_calf"]),
        ("FR_calf:broken", ["unknown fault kind", "locked", "weakened"]),
        ("FR_calf:locked:0.5", ["q_cen 0.5", "joint range", "-2.818", "-0.888"]),
        ("FR_calf:locked:stiff", ["q_cen in rad", "hold"]),
        ("RR_thigh:weakened:1.5", ["k_tau 1.5", "[0, 1]"]),
        ("RR_thigh:weakened:-0.1", ["k_tau -0.1", "[0, 1]"]),
        ("FR_calf", ["JOINT:KIND[:VALUE]", "none"]),
        ("FR_calf:locked:1:2", ["JOINT:KIND[:VALUE]"]),
    ],
)
def test_bad_fault_spec_is_one_clear_line(spec, words):
    ranges = torch.tensor([[-0.863, 0.863], [-0.686, 4.501], [-2.818, -0.888]] * 4)
    with pytest.raises(ConfigError) as info:
        parse_scenario([spec], 0.0, ranges)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message, (word, message)


def test_scenario_rejects_two_faults_on_one_joint_and_a_negative_onset():
    ranges = torch.tensor([[-0.863, 0.863], [-0.686, 4.501], [-2.818, -0.888]] * 4)
    with pytest.raises(ConfigError, match="one fault at a time"):
        parse_scenario(["FR_calf:locked", "FR_calf:weakened:0.1"], 0.0, ranges)
    with pytest.raises(ConfigError, match="onset must be >= 0"):
        parse_scenario(["FR_calf:locked"], -1.0, ranges)
    assert parse_scenario(["none"], 0.0, ranges).faults == []


@pytest.mark.parametrize("text", ["1,0", "1,0,0,0", "fast,0,0", ""])
def test_malformed_command_is_one_clear_line(text):
    with pytest.raises(ConfigError, match=r"three numbers vx,vy,yaw") as info:
        parse_command(text)
    assert "\n" not in str(info.value)
    assert parse_command("0.5,-0.2,0.1") == (0.5, -0.2, 0.1)


def test_a_fault_injected_mid_walk_sets_in_at_once_and_repairs(held_robot):
    """inject_faults (the viewer's F and C keys): no reset, f_t flips now, a `hold` lock clamps the
    joint at the angle it had at that moment; the healthy scenario frees it again."""
    env = FaultLocomotionEnv(task_cfg(3, robot=held_robot))
    force(env, ["none"])
    hold_in_air(env)
    actions = random_actions(230, 3)
    for a in actions[:30]:
        env.step(a)
    steps_before = env.episode_length_buf.clone()
    angle = env.joint_pos[:, FR_CALF].clone()
    env.inject_faults(parse_scenario(["FR_calf:locked:hold"], 0.0, env.joint_ranges.cpu()))
    expected = torch.zeros(3, 12)
    expected[:, FR_CALF] = 1.0
    assert torch.equal(env.faults.vector, expected)
    locked = []
    for a in actions[30:80]:
        obs, *_ = env.step(a)
        locked.append(env.joint_pos[:, FR_CALF].clone())
    assert torch.equal(obs["fault"], expected)
    assert torch.equal(env.episode_length_buf, steps_before + 50)  # the episode went on
    locked = torch.stack(locked)
    assert ((locked - angle).abs() <= Q_THR + PD_SLACK).all()
    env.inject_faults(parse_scenario(["none"], 0.0, env.joint_ranges.cpu()))
    assert not env.faults.vector.any()
    free = []
    for a in actions[80:]:
        env.step(a)
        free.append(env.joint_pos[:, FR_CALF].clone())
    free = torch.stack(free)  # the repaired calf follows its +-0.25 rad targets again
    swing_locked, swing_free = locked.amax(0) - locked.amin(0), free.amax(0) - free.amin(0)
    assert (swing_free > 0.3).all() and (swing_free > 2 * swing_locked).all()


def test_viewer_keys_change_the_command_and_inject_the_fault():
    from legged_fault.evaluation.play import handle_key

    env = FaultLocomotionEnv(task_cfg(2))
    command = [0.5, 0.0, 0.0]
    env.commands.fix(tuple(command))
    inject = parse_scenario(["RR_thigh:weakened:0.0"], 0.0, env.joint_ranges.cpu())
    for key in (265, 265, 263):  # up, up, left
        handle_key(env, key, command, inject)
    assert command == [0.7, 0.0, 0.2]
    assert torch.allclose(env.commands.command, torch.tensor([[0.7, 0.0, 0.2]] * 2))
    handle_key(env, ord("F"), command, inject)
    assert env.faults.vector[:, RR_THIGH].all() and env.faults.vector.sum() == 2
    assert (env.sim.torque_scale[:, RR_THIGH] == 0.0).all()
    handle_key(env, ord("C"), command, inject)
    assert not env.faults.vector.any() and (env.sim.torque_scale == 1.0).all()
