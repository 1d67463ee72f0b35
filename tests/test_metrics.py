"""The evaluation metrics on synthetic traces with known answers."""

import math

import pytest
import torch

from legged_fault.envs.faults import FaultScenario
from legged_fault.evaluation.ate import scenario_result
from legged_fault.metrics import (
    absolute_tracking_error,
    alive,
    ate_alive,
    detection_latency,
    fall_step,
    false_positive_rate,
    fault_metrics,
    mean_ci95,
    survival_rate,
)

T, DT = 10, 0.02
FR_CALF = 5


def forward(n: int, speed: float = 1.0) -> torch.Tensor:
    """(T, n, 3) a forward command (or velocity) of `speed` m/s."""
    return torch.tensor([speed, 0.0, 0.0]).expand(T, n, 3).clone()


def test_a_perfect_tracker_has_no_error_and_survives():
    done = torch.zeros(T, 3, dtype=torch.bool)
    ate = absolute_tracking_error(forward(3), forward(3), done)
    assert torch.equal(ate, torch.zeros(3)) and survival_rate(done) == 1.0


def test_a_fall_counts_the_command_from_the_fall_on():
    command, velocity = forward(3), forward(3)
    velocity[:, 1] = torch.tensor([0.7, 0.0, 0.0])  # env 1 walks 0.3 m/s too slow throughout
    velocity[:, 2, 1] = 0.4  # env 2 drifts sideways at 0.4 m/s ...
    done = torch.zeros(T, 3, dtype=torch.bool)
    done[4, 2] = True  # ... and falls at step 4: its respawned velocity afterwards must not count
    velocity[5:, 2] = torch.tensor([1.0, 0.0, 0.0])
    ate = absolute_tracking_error(velocity, command, done)
    torch.testing.assert_close(ate, torch.tensor([0.0, 0.3, (4 * 0.4 + 6 * 1.0) / T]))
    assert fall_step(done).tolist() == [T, T, 4]
    assert alive(done)[:, 2].tolist() == [True] * 4 + [False] * 6
    assert survival_rate(done) == pytest.approx(2 / 3)


def test_ate_alive_counts_each_robot_until_its_fall():
    command, velocity = forward(3), forward(3)
    velocity[:, 0] = torch.tensor([0.8, 0.0, 0.0])  # robot 0 walks 0.2 m/s too slow and never falls
    velocity[:, 1, 1] = 0.4  # robot 1 drifts at 0.4 m/s for its 3 steps up, then lies still
    velocity[3:, 1] = 0.0
    done = torch.zeros(T, 3, dtype=torch.bool)
    done[3, 1] = True
    done[0, 2] = True  # robot 2 is down from the first step: no step up to average
    torch.testing.assert_close(ate_alive(velocity, command, done)[:2], torch.tensor([0.2, 0.4]))
    assert ate_alive(velocity, command, done)[2].isnan()
    # the scenario's value averages the robots up for a step or more; the ATE charges the falls
    arrays = {"base_lin_vel": velocity.numpy(), "command": command.numpy(), "done": done.numpy()}
    result = scenario_result("none", FaultScenario([]), arrays)
    assert result["ate_alive"] == pytest.approx(0.3) and result["ate"] == pytest.approx((0.2 + 0.82 + 1.0) / 3)
    # nobody up: null; nobody down: the ATE itself
    assert scenario_result("none", FaultScenario([]), arrays | {"done": torch.ones(T, 3).numpy()})["ate_alive"] is None
    standing = scenario_result("none", FaultScenario([]), arrays | {"done": torch.zeros(T, 3).numpy()})
    assert standing["ate_alive"] == standing["ate"]


def test_falling_at_once_costs_the_whole_command():
    done = torch.zeros(T, 1, dtype=torch.bool)
    done[0, 0] = True
    assert absolute_tracking_error(forward(1), forward(1, 0.5), done).item() == pytest.approx(0.5)


def fr_calf_fault(n: int = 1) -> torch.Tensor:
    truth = torch.zeros(n, T, 12)
    truth[..., FR_CALF] = 1.0
    return truth


def test_a_late_detection_lowers_f1_and_exact_match():
    truth = fr_calf_fault()
    prob = torch.zeros(1, T, 12)
    prob[0, 4:, FR_CALF] = 0.9  # detected from step 4 on: 6 of 10 steps right
    scores = fault_metrics(prob, truth)
    assert scores["fault_f1"].item() == pytest.approx(2 * 6 / (2 * 6 + 4))
    assert scores["fault_exact"].item() == pytest.approx(0.6)
    assert false_positive_rate(prob, truth).item() == 0.0
    window = torch.arange(T)[None] >= 2  # leave the first two steps out
    scores = fault_metrics(prob, truth, window)
    assert scores["fault_f1"].item() == pytest.approx(2 * 6 / (2 * 6 + 2))
    assert scores["fault_exact"].item() == pytest.approx(6 / 8)


def test_fault_scores_per_env_and_edge_cases():
    truth = torch.cat([fr_calf_fault(), torch.zeros(2, T, 12)])  # env 0 faulty, envs 1 and 2 healthy
    prob = torch.zeros(3, T, 12)
    prob[0, :, FR_CALF + 1] = 0.9  # env 0: the wrong joint, all the time
    prob[1, 3, 0] = 0.6  # env 1: one false alarm on one step
    scores = fault_metrics(prob, truth)
    assert scores["fault_f1"].tolist() == [0.0, 0.0, 1.0]  # env 2: nothing to find, nothing claimed
    assert scores["fault_exact"].tolist() == pytest.approx([0.0, 0.9, 1.0])
    fpr = false_positive_rate(prob, truth)
    assert fpr.tolist() == pytest.approx([1 / 11, 1 / (12 * T), 0.0])
    nothing = torch.zeros(3, T, dtype=torch.bool)
    assert fault_metrics(prob, truth, nothing)["fault_f1"].isnan().all()
    assert false_positive_rate(prob, truth, nothing).isnan().all()


def test_detection_latency():
    time = torch.arange(1, 301) * DT  # 6 s at 50 Hz, fault at 3 s
    prob = torch.zeros(300)
    prob[40] = 0.9  # a false alarm at 0.82 s, before the onset, is not a detection
    prob[174:] = 0.8  # above the threshold from t = 3.5 s
    assert detection_latency(prob, time, 3.0) == pytest.approx(0.5)
    assert detection_latency(torch.full((300,), 0.4), time, 3.0) is None
    assert detection_latency(torch.ones(300), time, 3.0) == pytest.approx(0.0)


def test_mean_ci95_over_many_envs_uses_the_normal_quantile():
    values = [float(v % 2) for v in range(100)]  # 0, 1, 0, 1, ...: mean 0.5
    mean, half = mean_ci95(values)
    assert mean == 0.5 and half == pytest.approx(1.96 * 0.5025189 / math.sqrt(100), rel=1e-5)
