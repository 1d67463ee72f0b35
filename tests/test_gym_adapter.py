"""The gymnasium VectorEnv adapter: registration, spaces, NEXT_STEP autoreset, seeding, partial
resets, and the standard wrappers RecordEpisodeStatistics and NormalizeObservation."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

from legged_fault.config import ConfigError
from legged_fault.envs.gym_adapter import ENV_ID, FaultLocomotionVectorEnv
from legged_fault.envs.rewards import default_terms
from tests.task_helpers import turn_over

FAST = {"terrain.preset": "flat", "sim.threads": 1, "pushes.enabled": False}
SHORT = FAST | {"episode_length": 0.1}  # 5 policy steps
GRAVITY = slice(3, 6)
LAST_ACTION = slice(33, 45)


def make(num_envs: int = 4, overrides=FAST, **kwargs) -> FaultLocomotionVectorEnv:
    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        overrides=dict(overrides), **kwargs)


def test_make_vec_builds_it_by_id_and_by_module_path():
    envs = make(3)
    assert isinstance(envs, FaultLocomotionVectorEnv) and envs.num_envs == 3
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert not envs.env.cfg.auto_reset  # the adapter, not the task, resets done envs
    lazy = gym.make_vec(f"legged_fault.envs.gym_adapter:{ENV_ID}", num_envs=2,
                        vectorization_mode="vector_entry_point", overrides=FAST)
    assert lazy.num_envs == 2


def test_spaces_match_the_arrays():
    envs = make(4)
    assert envs.single_observation_space.shape == (45,) and envs.observation_space.shape == (4, 45)
    assert envs.single_action_space.shape == (12,) and envs.action_space.shape == (4, 12)
    obs, info = envs.reset(seed=1)
    assert obs.dtype == np.float32 and obs in envs.observation_space and info == {}
    envs.action_space.seed(0)
    obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample() * 0.1)
    assert obs.dtype == np.float32 and obs in envs.observation_space
    assert rewards.shape == (4,) and rewards.dtype == np.float32
    assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_ and terminated.shape == (4,)
    critic = make(2, obs_group="privileged")
    assert critic.single_observation_space.shape == (250,) and critic.reset()[0].shape == (2, 250)


def test_unknown_observation_group_names_the_allowed_ones():
    with pytest.raises(ConfigError, match=r"unknown; allowed: policy, history, privileged, base_lin_vel, fault"):
        make(2, obs_group="camera")


def test_next_step_autoreset_after_a_time_out():
    # the penalties off, so that every step reward of an episode is above 0
    penalties = {f"rewards.terms.{name}.weight": 0.0 for name, term in default_terms().items() if term.weight < 0}
    envs = make(3, SHORT | penalties)
    envs.reset(seed=0)
    actions = np.full((3, 12), 0.5, np.float32)
    for t in range(5):
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        assert truncated.tolist() == [t == 4] * 3 and not terminated.any()
    # the step that ends the episode returns its last observation: the action is still in it
    np.testing.assert_allclose(obs[:, LAST_ACTION], 0.5)
    assert (rewards != 0).all()
    # the next step starts a new episode: fresh spawn, the action ignored, reward 0, no flags
    obs, rewards, terminated, truncated, _ = envs.step(np.full((3, 12), 0.9, np.float32))
    assert (rewards == 0).all() and not terminated.any() and not truncated.any()
    np.testing.assert_array_equal(obs[:, LAST_ACTION], 0.0)
    assert (envs.env.episode_length_buf == 0).all()
    # and the one after is a normal step of the new episode
    obs, rewards, terminated, truncated, _ = envs.step(actions)
    np.testing.assert_allclose(obs[:, LAST_ACTION], 0.5)
    assert (envs.env.episode_length_buf == 1).all() and not truncated.any()


def test_next_step_autoreset_after_a_fall():
    envs = make(3)
    envs.reset(seed=0)
    envs.step(np.zeros((3, 12), np.float32))
    turn_over(envs.env, 1)
    obs, _, terminated, truncated, _ = envs.step(np.zeros((3, 12), np.float32))
    assert terminated.tolist() == [False, True, False] and not truncated.any()
    assert obs[1, GRAVITY][2] > 0.9  # the terminal observation, upside down
    obs, rewards, terminated, truncated, _ = envs.step(np.zeros((3, 12), np.float32))
    assert obs[1, GRAVITY][2] < -0.9 and rewards[1] == 0 and not terminated[1] and not truncated[1]
    assert not terminated.any()


def test_seeded_reset_repeats_the_rollout_and_reset_mask_resets_only_those():
    envs = make(4, SHORT | {"pushes.enabled": True, "pushes.interval": "0.04,0.06"})
    actions = np.random.default_rng(0).uniform(-1, 1, (12, 4, 12)).astype(np.float32)

    def run() -> list[np.ndarray]:
        out = [envs.reset(seed=7)[0]]
        for a in actions:
            out += list(envs.step(a)[:4])
        return out

    first, again = run(), run()
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    assert not np.array_equal(envs.reset(seed=8)[0], first[0])
    for _ in range(2):
        envs.step(actions[0])
    obs_before = envs.step(actions[0])[0]
    obs, _ = envs.reset(options={"reset_mask": np.array([True, False, False, True])})
    assert envs.env.episode_length_buf.tolist() == [0, 3, 3, 0]
    np.testing.assert_array_equal(obs[[1, 2]], obs_before[[1, 2]])
    with pytest.raises(ConfigError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.array([True, False])})


def test_works_under_record_episode_statistics_and_normalize_observation():
    envs = NormalizeObservation(RecordEpisodeStatistics(make(4, SHORT)))
    obs, _ = envs.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (4, 45)
    rng = np.random.default_rng(1)
    returns, episodes = np.zeros(4), []
    for _ in range(12):  # two 5-step episodes and their reset steps
        obs, rewards, terminated, truncated, info = envs.step(rng.uniform(-1, 1, (4, 12)).astype(np.float32))
        assert np.isfinite(obs).all() and obs.dtype == np.float32
        returns += rewards
        if "episode" in info:
            episodes.append(info["episode"])
            np.testing.assert_allclose(info["episode"]["r"], returns, rtol=1e-5)
            returns[:] = 0.0
    assert len(episodes) == 2
    for episode in episodes:
        assert episode["l"].tolist() == [5] * 4  # the reset steps do not count
    # the observations were normalised with running statistics over all of them
    assert envs.obs_rms.count > 40 and abs(float(obs.mean())) < 2.0
