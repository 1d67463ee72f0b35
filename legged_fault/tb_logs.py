"""Reading the scalars a run wrote to its tensorboard event files."""

from __future__ import annotations

from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from legged_fault.config import ConfigError


def event_files(run_dir: str | Path) -> list[Path]:
    return sorted(Path(run_dir).glob("events.out.tfevents*"))


def read_scalars(run_dir: str | Path) -> dict[str, tuple[list[int], list[float]]]:
    """tag -> (iterations, values) for every scalar in the run folder's event files."""
    if not event_files(run_dir):
        raise ConfigError(f"{run_dir} holds no tensorboard event files (is it a `legged-fault train` run folder?)")
    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})  # 0: keep every point
    acc.Reload()
    return {tag: ([e.step for e in acc.Scalars(tag)], [e.value for e in acc.Scalars(tag)])
            for tag in acc.Tags()["scalars"]}
