"""A CI-sized learning run: DreamFLEX on flat ground for about 45 s (80 iterations of 128 envs)
must track its forward command better and estimate its velocity better than at the start.

Measured on the 2-core development machine (torch seeds 0 and 1): the tracking kernel rose
0.138 -> 0.638 and 0.135 -> 0.685; on the trained policy's own steps the estimator's |v_hat - v|
was 0.536 and 0.678 m/s untrained and 0.234 and 0.222 m/s trained. With the CPU experiment's
bfloat16 updates (on a CPU with AMX), seed 0: 0.138 -> 0.648, and 0.513 -> 0.220 m/s. The margins
below are half the smaller gain and a ratio well above the larger one measured."""

from __future__ import annotations

import copy

import torch

from legged_fault.envs import rewards
from legged_fault.envs.locomotion_env import FaultLocomotionEnv
from legged_fault.runners.runner import FaultRunner
from legged_fault.runners.variants import train_cfg
from legged_fault.train import load_experiment

ITERATIONS = 80
SEED = 0
TRACKING_GAIN = 0.25  # kernel, 0..1
ERROR_RATIO = 0.6  # trained / untrained |v_hat - v|
LEARN = {
    "task.sim.num_envs": 128, "task.sim.threads": 2, "task.terrain.preset": "flat", "max_iterations": ITERATIONS,
    "task.commands.lin_vel_x": (0.3, 1.0), "task.commands.lin_vel_y": (0.0, 0.0), "task.commands.yaw_rate": (0.0, 0.0),
    "task.pushes.enabled": False, "task.faults.fault_probability": 0.0,
    "algorithm.model.actor_hidden_dims": (128, 128), "algorithm.model.critic_hidden_dims": (128, 128),
}


# the tracking terms and the penalties that shape a gait: with the full set the first minutes are
# slower (the hour-long run's mean reward stays near 0 for its first ~200 iterations)
REWARDS = ("track_lin_vel", "track_yaw_rate", "lin_vel_z", "ang_vel_xy", "orientation", "action_rate")


def learning_runner() -> FaultRunner:
    torch.manual_seed(SEED)
    cfg = load_experiment("cpu", LEARN)
    cfg.task.rewards.terms = {name: cfg.task.rewards.terms[name] for name in REWARDS}
    cfg.task.faults.update_interval = cfg.algorithm.num_steps_per_env
    env = FaultLocomotionEnv(cfg.task)
    return FaultRunner(env, train_cfg(cfg.variant, cfg.algorithm, "rl"), None, "cpu", cfg.variant)


def evaluate(runner: FaultRunner, reference=None, steps: int = 150) -> tuple[float, float, float | None]:
    """Over `steps` steps of the policy as it trains (sampled actions: early on its mean action alone
    barely walks) from fresh episodes: the mean forward-tracking
    kernel (1 = perfect), the mean |v_hat - v| (m/s) of the actor's estimator and, on the very same
    observations, that of `reference` (an actor, e.g. the untrained one)."""
    env, actor = runner.env, runner.alg.actor
    env.reset_envs(torch.arange(env.num_envs))
    policy = runner.alg.get_policy()
    obs = env.get_observations()
    tracking, error, reference_error = [], [], []
    with torch.inference_mode():
        for _ in range(steps):
            actions = policy(obs, stochastic_output=True)
            error.append((actor.last_estimate.lin_vel - obs["base_lin_vel"]).norm(dim=1).mean())
            if reference is not None:
                reference_error.append((reference.estimate(obs).lin_vel - obs["base_lin_vel"]).norm(dim=1).mean())
            obs, *_ = env.step(actions)
            tracking.append(rewards.track_lin_vel(env).mean())
    mean = lambda values: float(torch.stack(values).mean())  # noqa: E731
    return mean(tracking), mean(error), mean(reference_error) if reference is not None else None


def test_a_minute_of_training_raises_tracking_and_lowers_the_velocity_estimate_error():
    runner = learning_runner()
    untrained = copy.deepcopy(runner.alg.actor)  # the estimator and its observation normaliser as they start
    tracking_before, _, _ = evaluate(runner)
    runner.learn(ITERATIONS)
    tracking_after, error_after, error_before = evaluate(runner, reference=untrained)
    print(f"tracking {tracking_before:.3f} -> {tracking_after:.3f}; on the trained policy's steps "
          f"|v_hat - v| {error_before:.3f} (untrained) -> {error_after:.3f}")
    assert tracking_after > tracking_before + TRACKING_GAIN
    assert error_after < ERROR_RATIO * error_before
