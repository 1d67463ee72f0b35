"""`legged-fault eval transition`: the protocol of paper Fig. 6, a joint failing in mid-walk.

By default one robot on flat ground is commanded 0.7 m/s forward for 8 s and its FR calf locks
(at the default angle) at t = 3 s. The figure shows (a) foot contacts, (b) the estimated fault-vector
entry of the failed joint, (c) commanded, actual and estimated forward velocity; the numbers are the
detection latency (onset until the estimate is first above 0.5) and the velocity errors before and
after the onset. A robot that falls is measured and drawn up to its fall.
"""

from __future__ import annotations

import json

import numpy as np
import torch
from matplotlib.figure import Figure

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, check_out_path
from legged_fault.envs.commands import parse_command
from legged_fault.envs.robot import JOINT_NAMES, LEGS
from legged_fault.evaluation.protocol import eval_task, finite_or_none, rollout_checkpoint, scenario
from legged_fault.metrics import FAULT_THRESHOLD, detection_latency, fall_step, tracking_error
from legged_fault.runners.policy_io import history_frames, read_policy_checkpoint

SETTLE = 1.0  # s: the "before" errors skip the start from standing still
CONTACT_FORCE = 1.0  # N on a foot, as the task counts a contact


def _mean(values: torch.Tensor, where: torch.Tensor) -> float | None:
    return finite_or_none(float(values[where].mean())) if where.any() else None


def until_fall(arrays: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], float | None]:
    """Env 0's rows up to its fall (it respawns after one: another run) and the time it fell, if it did."""
    end = int(fall_step(torch.from_numpy(arrays["done"][:, :1])))
    fell_at = float(arrays["time"][end]) if end < len(arrays["time"]) else None
    return {key: value[:end] for key, value in arrays.items()}, fell_at


def transition_metrics(arrays: dict[str, np.ndarray], joint: int, onset: float) -> dict:
    """Env 0's detection latency and velocity errors before / after the onset."""
    trace = {key: torch.from_numpy(value) for key, value in arrays.items()}
    t = trace["time"]
    before, after = (t >= SETTLE) & (t < onset), t >= onset
    error = tracking_error(trace["base_lin_vel"], trace["command"])[:, 0]
    out = {"estimates_fault": "fault_estimate" in trace, "detection_latency": None,
           "tracking_error_before": _mean(error, before), "tracking_error_after": _mean(error, after)}
    if out["estimates_fault"]:
        out["detection_latency"] = detection_latency(trace["fault_estimate"][:, 0, joint], t, onset)
    if "lin_vel_estimate" in trace:
        est_error = (trace["lin_vel_estimate"] - trace["base_lin_vel"])[:, 0, :2].norm(dim=-1)
        out["lin_vel_estimate_error_before"] = _mean(est_error, before)
        out["lin_vel_estimate_error_after"] = _mean(est_error, after)
    return out


def transition_figure(arrays: dict[str, np.ndarray], joint: int, onset: float, seconds: float,
                      fell_at: float | None, variant: str) -> Figure:
    t = arrays["time"]
    fig = Figure(figsize=(8, 7.5), layout="constrained")
    if fell_at is not None:
        fig.suptitle(f"the robot fell at {fell_at:.2f} s")
    contacts, fault, velocity = fig.subplots(3, 1, sharex=True)
    for k in range(len(LEGS)):  # (a) a gait diagram: a bar where the foot touches the ground
        contacts.fill_between(t, k - 0.4, k + 0.4, where=arrays["foot_contact_force"][:, 0, k] > CONTACT_FORCE,
                              step="mid", color="0.3", linewidth=0)
    contacts.set(yticks=range(len(LEGS)), yticklabels=LEGS, ylim=(len(LEGS) - 0.4, -0.6), title="(a) foot contacts")
    name = JOINT_NAMES[joint]
    fault.step(t, arrays["fault"][:, 0, joint], where="post", color="k", linestyle="--", label=f"true f ({name})")
    if "fault_estimate" in arrays:
        fault.plot(t, arrays["fault_estimate"][:, 0, joint], color="tab:red", label=f"estimated f ({name})")
    else:
        fault.text(0.5, 0.75, f"variant {variant} estimates no fault vector", transform=fault.transAxes, ha="center",
                   bbox={"facecolor": "white", "edgecolor": "none"})
    fault.axhline(FAULT_THRESHOLD, color="0.6", linestyle=":", label="threshold")
    fault.set(ylim=(-0.05, 1.05), title="(b) fault-vector estimate of the failed joint")
    velocity.plot(t, arrays["command"][:, 0, 0], color="k", linestyle="--", label="commanded")
    velocity.plot(t, arrays["base_lin_vel"][:, 0, 0], color="tab:blue", label="actual")
    if "lin_vel_estimate" in arrays:
        velocity.plot(t, arrays["lin_vel_estimate"][:, 0, 0], color="tab:orange", label="estimated")
    velocity.set(xlabel="time (s)", ylabel="v_x (m/s)", title="(c) forward velocity", xlim=(0, seconds))
    for ax in (contacts, fault, velocity):
        ax.axvline(onset, color="tab:red", linewidth=1, alpha=0.6, label="onset")
    for ax in (fault, velocity):
        ax.legend(fontsize="small")
    return fig


def evaluate_transition(checkpoint: str, out: str, json_out: str | None = None, fault: str = "FR_calf:locked",
                        onset: float = 3.0, seconds: float = 8.0, command: str = "0.7,0,0", seed: int = 0,
                        overrides: list[str] | None = None) -> dict:
    """Check every input, run the transition, write the figure (and JSON) atomically."""
    png = check_out_path("--out", out, (".png",))
    json_path = check_out_path("--json", json_out, (".json",)) if json_out else None
    ckpt = read_policy_checkpoint(checkpoint)
    velocity = parse_command(command)
    cfg = eval_task(history_frames(ckpt), 1, "flat", seconds, seed, overrides)
    faults = scenario([fault], onset, cfg)
    if not faults.faults:
        raise ConfigError(f"--fault {fault!r}: the transition needs a joint fault, e.g. FR_calf:locked")
    if not onset < seconds:
        raise ConfigError(f"--onset {onset} s must come before the end of the run (--seconds {seconds})")
    joint = faults.faults[0].joint
    _, (arrays,) = rollout_checkpoint(checkpoint, ckpt, cfg, [faults], velocity, seconds)
    arrays, fell_at = until_fall(arrays)
    result = {"checkpoint": checkpoint, "variant": ckpt["variant"], "fault": fault, "onset": onset, "seconds": seconds,
              "command": list(velocity), "seed": seed, "fell_at": fell_at} | transition_metrics(arrays, joint, onset)
    figure = transition_figure(arrays, joint, onset, seconds, fell_at, ckpt["variant"])
    write_atomic(png, lambda f: figure.savefig(f, format="png", dpi=120))
    if json_path:
        write_atomic(json_path, lambda f: f.write(json.dumps(result, indent=2).encode()))
    print(f"eval transition: {fault} at {onset} s: "
          f"detection latency {_text(result['detection_latency'], 's', _undetected(result))}, "
          f"velocity error before {_text(result['tracking_error_before'], 'm/s')}, "
          f"after {_text(result['tracking_error_after'], 'm/s')} -> {png}")
    return result


def _undetected(result: dict) -> str:
    """What a missing detection latency means: never above the threshold, or no f_t to detect with."""
    return "never" if result["estimates_fault"] else "none (no fault vector estimated)"


def _text(value: float | None, unit: str, missing: str = "-") -> str:
    return missing if value is None else f"{value:.3f} {unit}"
