"""rsl-rl's OnPolicyRunner, extended: CPU multi-process (gloo), atomic checkpoints that carry the
variant, the observation layout and the curricula, and a resume that continues the count."""

from __future__ import annotations

import os
import time
from collections import defaultdict
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError

# 2: FEMNet's FiLM learns from PPO (zero at start), the history holds six frames; 1: neither
CHECKPOINT_FORMAT = 2


def atomic_save(obj, path: str) -> None:
    write_atomic(Path(path), lambda f: torch.save(obj, f))


def obs_layout(obs) -> dict[str, int]:
    return {key: int(value.shape[-1]) for key, value in obs.items()}


def read_checkpoint(path: str, map_location: str = "cpu") -> dict:
    try:
        return torch.load(path, weights_only=False, map_location=map_location)
    except FileNotFoundError:
        raise ConfigError(f"checkpoint {path!r} does not exist") from None
    except Exception as exc:  # a truncated or foreign file
        raise ConfigError(f"cannot load checkpoint {path!r}: "
                          f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}") from None


def check_checkpoint(ckpt: dict, path: str, variant: str, phase: str, layout: dict[str, int],
                     resume: bool = False) -> None:
    """Refuse a checkpoint of another variant, phase or observation layout; to resume, also one
    of an older training format (it still loads for evaluation and export)."""
    if "variant" not in ckpt:
        raise ConfigError(f"checkpoint {path!r} was not written by legged_fault (no variant recorded)")
    if (ckpt["variant"], ckpt.get("phase", "rl")) != (variant, phase):
        raise ConfigError(f"checkpoint {path!r} is of variant {ckpt['variant']!r} ({ckpt.get('phase', 'rl')}), "
                          f"not {variant!r} ({phase}): train or load it with --variant {ckpt['variant']}")
    if resume and ckpt.get("format", 1) != CHECKPOINT_FORMAT:
        raise ConfigError(f"checkpoint {path!r} is of training format {ckpt.get('format', 1)}, before FiLM learnt "
                          f"from PPO (format {CHECKPOINT_FORMAT}): it loads for eval, rollout, play and export, "
                          "but cannot be resumed; start a new run")
    if ckpt["obs_layout"] != layout:
        raise ConfigError(f"checkpoint {path!r} expects observation groups {ckpt['obs_layout']}, "
                          f"the env gives {layout}")


def collect(alg, env, num_steps: int, clock: dict[str, float] | None = None) -> None:
    """One rollout into the algorithm's storage, as OnPolicyRunner.learn collects it; with `clock`,
    the seconds spent in policy inference (`inference`) and in the env (`simulation`) add up there."""
    clock = defaultdict(float) if clock is None else clock
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(num_steps):
            start = time.perf_counter()
            actions = alg.act(obs)
            middle = time.perf_counter()
            obs, rewards, dones, extras = env.step(actions)
            end = time.perf_counter()
            alg.process_env_step(obs, rewards, dones, extras)
            clock["inference"] += (middle - start) + (time.perf_counter() - end)
            clock["simulation"] += end - middle
        alg.compute_returns(obs)


class FaultRunner(OnPolicyRunner):
    def __init__(self, env, train_cfg: dict, log_dir: str | None, device: str, variant: str, phase: str = "rl"):
        self.variant, self.phase = variant, phase
        super().__init__(env, train_cfg, log_dir, device)

    def _configure_multi_gpu(self) -> None:
        """rsl-rl assumes CUDA + NCCL; on the CPU each rank joins a gloo group instead."""
        if torch.device(self.device).type == "cuda" or int(os.getenv("WORLD_SIZE", "1")) == 1:
            super()._configure_multi_gpu()
            return
        self.gpu_world_size = int(os.environ["WORLD_SIZE"])
        self.gpu_global_rank = int(os.getenv("RANK", "0"))
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        self.is_distributed = True
        self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                 "world_size": self.gpu_world_size}
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="gloo", rank=self.gpu_global_rank,
                                                 world_size=self.gpu_world_size)

    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved |= {"format": CHECKPOINT_FORMAT, "iter": self.current_learning_iteration, "infos": infos,
                  "variant": self.variant,
                  "phase": self.phase, "obs_layout": obs_layout(self.env.get_observations()), "train_cfg": self.cfg,
                  "env_state": self.env.state_dict()}
        atomic_save(saved, path)
        self.logger.save_model(path, self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:
        """Resume: every network, optimizer and curriculum; training continues at the next iteration."""
        ckpt = read_checkpoint(path, map_location or self.device)
        check_checkpoint(ckpt, path, self.variant, self.phase, obs_layout(self.env.get_observations()), resume=True)
        self.alg.load(ckpt, load_cfg, strict)
        # checkpoints written before the env saved its step count: one rollout per finished iteration
        steps = (ckpt["iter"] + 1) * self.cfg["num_steps_per_env"]
        self.env.load_state_dict({"steps": steps} | ckpt["env_state"])
        self.current_learning_iteration = ckpt["iter"] + 1
        return ckpt["infos"]

    def load_teacher(self, path: str) -> None:
        """Distillation: take the teacher from a finished teacher phase."""
        ckpt = read_checkpoint(path, self.device)
        check_checkpoint(ckpt, path, self.variant, "teacher", obs_layout(self.env.get_observations()))
        self.alg.load(ckpt, None, strict=True)
