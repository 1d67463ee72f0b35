"""The left-right mirror (envs/symmetry.py) and PPO's symmetry augmentation (runners/mirror.py)."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest
import torch

from legged_fault.config import ConfigError
from legged_fault.envs.locomotion_env import FaultLocomotionEnv
from legged_fault.envs.observations import ObservationCfg, policy_terms
from legged_fault.envs.robot import GO1_XML, RobotCfg, joint_index
from legged_fault.runners.mirror import augment, symmetry_cfg
from legged_fault.runners.runner import collect
from legged_fault.runners.variants import AlgorithmCfg, train_cfg
from legged_fault.train import train
from tests.task_helpers import task_cfg


def _mirror_state(qpos: torch.Tensor, qvel: torch.Tensor, joints) -> tuple[torch.Tensor, torch.Tensor]:
    """Reflect a free-floating Go1 through the world's x-z plane (MuJoCo's qpos / qvel layout)."""
    qpos, qvel = qpos.clone(), qvel.clone()
    qpos[:, 1] *= -1  # y
    qpos[:, 3:7] *= torch.tensor([1.0, -1.0, 1.0, -1.0], dtype=qpos.dtype)  # (w, x, y, z) -> (w, -x, y, -z)
    qpos[:, 7:] = joints(qpos[:, 7:].float()).to(qpos.dtype)  # absolute angles: the default pose is symmetric
    qvel[:, :3] *= torch.tensor([1.0, -1.0, 1.0], dtype=qvel.dtype)  # world-frame linear velocity
    qvel[:, 3:6] *= torch.tensor([-1.0, 1.0, -1.0], dtype=qvel.dtype)  # body-frame angular velocity
    qvel[:, 6:] = joints(qvel[:, 6:].float()).to(qvel.dtype)
    return qpos, qvel


def _symmetric_go1(path) -> str:
    """The Go1 with its mass distribution made exactly left-right symmetric: the Unitree model's
    trunk and calves carry small lateral offsets (the real robot is not a perfect mirror image)."""
    spec = mujoco.MjSpec.from_file(str(GO1_XML))
    trunk = spec.body("trunk")
    trunk.ipos[1] = 0.0
    trunk.iquat = np.array([0.0, trunk.iquat[1], 0.0, trunk.iquat[3]]) / np.hypot(trunk.iquat[1], trunk.iquat[3])
    for right, left in (("FR", "FL"), ("RR", "RL")):
        for part in ("hip", "thigh", "calf"):
            r, lt = spec.body(f"{right}_{part}"), spec.body(f"{left}_{part}")
            r.mass, r.inertia = lt.mass, lt.inertia.copy()
            r.ipos = lt.ipos * np.array([1.0, -1.0, 1.0])
            r.iquat = lt.iquat * np.array([1.0, -1.0, 1.0, -1.0])  # the reflected principal axes
    path.write_text(spec.to_xml())
    return str(path)


def test_mirrored_robots_move_as_mirror_images(tmp_path):
    """Robot 1 starts as the mirror image of robot 0 and gets the mirrored actions: every step its
    observations are the mirror of robot 0's and its reward is robot 0's."""
    robot = RobotCfg(model_path=_symmetric_go1(tmp_path / "go1_symmetric.xml"))
    env = FaultLocomotionEnv(task_cfg(2, robot=robot, observations=ObservationCfg(noise=False)))
    mirror = env.mirror
    g = torch.Generator().manual_seed(0)
    qpos, qvel = env.sim.qpos.clone(), env.sim.qvel.clone()
    qpos[0, 2] += 0.05  # drop it from a little higher, tilted and moving, so every term is non-zero
    qpos[0, 3:7] = torch.tensor([0.99, 0.06, -0.05, 0.1], dtype=qpos.dtype)
    qpos[0, 3:7] /= qpos[0, 3:7].norm()
    qpos[0, 7:] += 0.2 * torch.rand(12, generator=g, dtype=qpos.dtype) - 0.1
    qvel[0] = torch.randn(18, generator=g, dtype=qvel.dtype) * 0.5
    m_qpos, m_qvel = _mirror_state(qpos[:1], qvel[:1], mirror.actions)
    m_qpos[:, :2] = qpos[1, :2]  # at robot 1's own place (flat ground: only the reflection matters)
    qpos[1], qvel[1] = m_qpos[0], m_qvel[0]
    env.sim.reset(torch.arange(2), qpos, qvel)
    env.commands.command[0] = torch.tensor([0.8, 0.3, -0.5])
    env.commands.command[1] = torch.tensor([0.8, -0.3, 0.5])
    actions = 2 * torch.rand(6, 12, generator=g) - 1
    for a in actions:
        obs, rewards, *_ = env.step(torch.stack([a, mirror.actions(a[None])[0]]))
        for group in ("policy", "privileged", "base_lin_vel"):
            torch.testing.assert_close(obs[group][1], mirror.obs[group](obs[group][:1])[0], atol=2e-3, rtol=1e-3)
        assert rewards[1].item() == pytest.approx(rewards[0].item(), abs=1e-4)
    assert obs["policy"][0, :3].abs().min() > 1e-3  # the angular velocity was really mirrored, not zero


def test_mirror_swaps_left_and_right_legs():
    env = FaultLocomotionEnv(task_cfg(1))
    mirror = env.mirror
    fault = torch.zeros(1, 12)
    fault[0, joint_index("FL_calf")] = 1.0
    assert mirror.obs["fault"](fault)[0, joint_index("FR_calf")] == 1.0
    q = torch.zeros(1, 12)
    q[0, joint_index("RL_hip")], q[0, joint_index("RL_thigh")] = 0.3, 0.4
    mirrored = mirror.actions(q)[0]
    assert mirrored[joint_index("RR_hip")] == -0.3 and mirrored[joint_index("RR_thigh")] == 0.4


def test_augment_appends_the_mirror_and_is_an_involution():
    env = FaultLocomotionEnv(task_cfg(4))
    obs = env.get_observations()
    obs["next_policy"] = obs["policy"] + 1.0
    actions = torch.randn(4, 12)
    doubled, doubled_actions = augment(env, obs, actions)
    assert doubled.batch_size == torch.Size([8]) and doubled_actions.shape == (8, 12)
    assert torch.equal(doubled[:4]["history"], obs["history"]) and torch.equal(doubled_actions[:4], actions)
    torch.testing.assert_close(doubled[4:]["next_policy"], env.mirror.obs["policy"](obs["next_policy"]))
    back, back_actions = augment(env, doubled[4:], doubled_actions[4:])
    for key in obs.keys():
        torch.testing.assert_close(back[4:][key], obs[key])
    torch.testing.assert_close(back_actions[4:], actions)


def test_mirror_refuses_what_it_cannot_mirror():
    terms = policy_terms()
    terms["command"] = replace(terms["command"], mirror=None)  # e.g. a user's term that names none
    env = FaultLocomotionEnv(task_cfg(1, observations=ObservationCfg(policy=terms)))
    with pytest.raises(ConfigError, match="'command'"):
        env.mirror  # noqa: B018
    lopsided = RobotCfg(default_joint_pos=(0.1, 0.8, -1.5, -0.1, 0.9, -1.5) + (0.1, 1.0, -1.5, -0.1, 1.0, -1.5))
    env = FaultLocomotionEnv(task_cfg(1, robot=lopsided))
    with pytest.raises(ConfigError, match="symmetric robot.default_joint_pos"):
        env.mirror  # noqa: B018


def _asymmetry(actor, obs, env) -> float:
    """Mean squared gap between the policy's action for the mirrored observation and the mirror of its action."""
    with torch.no_grad():
        mirrored, _ = augment(env, obs)
        actions = actor(mirrored)
        n = obs.batch_size[0]
        return (actions[n:] - env.mirror.actions(actions[:n])).pow(2).mean().item()


@pytest.mark.parametrize("variant", ["dreamflex", "oracle"])
def test_mirror_augmentation_makes_the_policy_symmetric(tmp_path, variant):
    """The same rollouts and updates with and without the mirrored samples: with them, the policy
    acts on a mirrored state as the mirror of its action (a far smaller gap than PPO alone leaves)."""
    from tests.test_training import make_runner, small_cfg

    gaps = {}
    for mirrored in (False, True):
        torch.manual_seed(0)
        # 64 envs: enough faulty robots that every joint's fault is seen on both sides
        overrides = {"algorithm.mirror_augmentation": mirrored, "task.sim.num_envs": 64}
        runner = make_runner(small_cfg(tmp_path, variant, **overrides))
        for _ in range(6):
            collect(runner.alg, runner.env, runner.cfg["num_steps_per_env"])
            losses = runner.alg.update()
        assert ("symmetry" in losses) == mirrored  # rsl-rl logs the gap as Loss/symmetry
        obs = runner.env.get_observations()
        gaps[mirrored] = _asymmetry(runner.alg.get_policy(), obs, runner.env)
    assert gaps[True] < 0.5 * gaps[False]


def test_kim_mirrors_its_teacher_only():
    cfg = AlgorithmCfg(mirror_augmentation=True)
    assert train_cfg("kim", cfg, "teacher")["algorithm"]["symmetry_cfg"]["use_data_augmentation"]
    assert "symmetry_cfg" not in train_cfg("kim", cfg, "student")["algorithm"]  # rsl-rl's Distillation has none


def test_logged_gap_is_rsl_rl_symmetry_loss(tmp_path):
    """MirrorPPO reads the logged gap off the update's forward pass; rsl-rl's Symmetry computes the
    same value with one more forward pass."""
    from rsl_rl.extensions import Symmetry

    from tests.test_training import make_runner, small_cfg

    runner = make_runner(small_cfg(tmp_path, "oracle", **{"algorithm.mirror_augmentation": True}))
    alg = runner.alg
    collect(alg, runner.env, runner.cfg["num_steps_per_env"])
    batch = next(alg.storage.mini_batch_generator(4, 1))
    n = batch.observations.batch_size[0]
    alg.symmetry.augment_batch(batch, n)
    alg.actor(batch.observations, stochastic_output=True)
    ours = alg.symmetry.compute_loss(alg.actor, batch, n)
    theirs = Symmetry(runner.env, augment, use_data_augmentation=True).compute_loss(alg.actor, batch, n)
    assert ours.item() > 0 and ours.item() == pytest.approx(theirs.item(), rel=1e-5)


def test_the_storage_mirrors_each_minibatch_once_as_rsl_rl_would(tmp_path):
    """The mirror images the storage joins once per update give every epoch's batch exactly what
    rsl-rl's Symmetry makes of it (and what the estimator's steps learn from)."""
    from rsl_rl.extensions import Symmetry

    from tests.test_training import make_runner, small_cfg

    runner = make_runner(small_cfg(tmp_path, "dreamflex", **{"algorithm.mirror_augmentation": True}))
    alg, storage = runner.alg, runner.alg.storage
    collect(alg, runner.env, runner.cfg["num_steps_per_env"])
    torch.manual_seed(5)
    ours = list(storage.mini_batch_generator(2, 2))
    mirror, storage.mirror = storage.mirror, None
    torch.manual_seed(5)
    theirs = list(storage.mini_batch_generator(2, 2))
    storage.mirror = mirror
    assert not hasattr(theirs[0], "augmented_observations")
    assert ours[0].augmented_observations is ours[2].augmented_observations  # once, for both epochs
    rsl_rl = Symmetry(runner.env, augment, use_data_augmentation=True)
    for a, b in zip(ours, theirs, strict=True):
        n = a.observations.batch_size[0]
        alg.symmetry.augment_batch(a, n)
        rsl_rl.augment_batch(b, n)
        assert a.observations.batch_size[0] == 2 * n and set(a.observations.keys()) == set(b.observations.keys())
        for key in b.observations.keys():
            assert torch.equal(a.observations[key], b.observations[key]), key
        for name in ("actions", "old_actions_log_prob", "values", "advantages", "returns"):
            assert torch.equal(getattr(a, name), getattr(b, name)), name


def test_mirrored_training_saves_and_resumes(tmp_path):
    from tests.test_training import small_cfg

    overrides = {"algorithm.mirror_augmentation": True}
    assert [p.name for p in train(small_cfg(tmp_path, **overrides))] == ["model_1.pt"]
    assert [p.name for p in train(small_cfg(tmp_path, **overrides, max_iterations=4), resume=True)] == ["model_3.pt"]
    ckpt = torch.load(tmp_path / "dreamflex" / "model_3.pt", weights_only=False)
    assert ckpt["train_cfg"]["algorithm"]["symmetry_cfg"] == symmetry_cfg()  # strings only, no env inside
