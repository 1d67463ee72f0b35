"""Metrics that training logs and the evaluation reports, as small pure functions of per-step traces.

Traces are shaped (T, N, ...) for T policy steps of N envs; `done` (T, N) marks the steps after
which an env fell (or went unstable). An env is "alive" before its first such step.
"""

from __future__ import annotations

import math
import statistics

import torch

FAULT_THRESHOLD = 0.5  # an estimated f_t,i above it says "joint i has failed"
# Student t quantiles t_{0.975, df}, for the interval over a few seeds or envs (1.96 beyond 30)
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
        15: 2.131, 20: 2.086, 30: 2.042}


def mean_ci95(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% interval (nan for a single value)."""
    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, math.nan
    df = len(values) - 1
    t = T975.get(df) or next((T975[k] for k in sorted(T975) if k >= df), 1.96)
    return mean, t * statistics.stdev(values) / math.sqrt(len(values))


def fall_step(done: torch.Tensor) -> torch.Tensor:
    """(N,) index of each env's first done step; T for an env that never fell."""
    steps = done.shape[0]
    index = torch.arange(steps, device=done.device)[:, None].expand(done.shape)
    return torch.where(done.bool(), index, steps).min(dim=0).values


def alive(done: torch.Tensor) -> torch.Tensor:
    """(T, N) bool: the env has not fallen yet (the fall step itself counts as fallen)."""
    return torch.arange(done.shape[0], device=done.device)[:, None] < fall_step(done)


def tracking_error(lin_vel: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
    """(T, N) |v_xy - c_xy|, both in the body frame."""
    return (lin_vel[..., :2] - command[..., :2]).norm(dim=-1)


def absolute_tracking_error(lin_vel: torch.Tensor, command: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
    """(N,) ATE: the time mean of |v_xy - c_xy|; from its fall on an env counts |c_xy| (it makes no
    progress at all), so falling is never cheaper than walking badly."""
    fallen_error = command[..., :2].norm(dim=-1)
    return torch.where(alive(done), tracking_error(lin_vel, command), fallen_error).mean(dim=0)


def ate_alive(lin_vel: torch.Tensor, command: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
    """(N,) the time mean of |v_xy - c_xy| over each env's steps before its first done; nan for an
    env down from its first step. Beside the ATE, it tells walking badly from falling."""
    up = alive(done)
    error = torch.where(up, tracking_error(lin_vel, command), 0.0).sum(dim=0)
    steps = up.sum(dim=0)
    return torch.where(steps > 0, error / steps.clamp(min=1), torch.nan)


def survival_rate(done: torch.Tensor) -> float:
    """Fraction of envs that never fell."""
    return float((~done.bool().any(dim=0)).float().mean())


def _decisions(prob: torch.Tensor, truth: torch.Tensor, mask: torch.Tensor | None):
    pred, true = prob > FAULT_THRESHOLD, truth > 0.5
    keep = torch.ones(pred.shape[:-1], dtype=torch.bool, device=pred.device) if mask is None else mask.bool()
    return pred, true, keep


def fault_metrics(prob: torch.Tensor, truth: torch.Tensor, mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """Over the samples (dim -2) and joints (dim -1) of (..., S, 12) fault probabilities and true f_t:
    F1 of the failed-joint class over all entries, and the rate of samples with all 12 bits right.
    `mask` (..., S) leaves samples out; nan where none is left."""
    pred, true, keep = _decisions(prob, truth, mask)
    entries = keep[..., None]
    tp = (pred & true & entries).sum((-2, -1)).float()
    wrong = ((pred ^ true) & entries).sum((-2, -1)).float()  # false positives + false negatives
    f1 = 2 * tp / (2 * tp + wrong).clamp(min=1)
    f1 = torch.where(2 * tp + wrong == 0, torch.ones_like(f1), f1)  # nothing to find, none claimed: perfect, not 0/0
    samples = keep.sum(-1).float()
    exact = ((pred == true).all(-1) & keep).sum(-1).float() / samples
    return {"fault_f1": torch.where(samples > 0, f1, torch.nan), "fault_exact": exact}


def false_positive_rate(prob: torch.Tensor, truth: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Over (..., S, 12): the fraction of healthy joint entries estimated as failed (nan where none)."""
    pred, true, keep = _decisions(prob, truth, mask)
    healthy = ~true & keep[..., None]
    return (pred & healthy).sum((-2, -1)).float() / healthy.sum((-2, -1)).float()


def detection_latency(prob: torch.Tensor, time: torch.Tensor, onset: float) -> float | None:
    """Seconds from the onset until the estimate (T,) of the failed joint is first above the
    threshold at or after it; None if it never is. `time` (T,) is each step's end."""
    hits = ((time >= onset - 1e-9) & (prob > FAULT_THRESHOLD)).nonzero().flatten()
    return None if len(hits) == 0 else float(time[hits[0]]) - onset
