"""`legged-fault plot curves`: the learning curves of several runs in one figure (paper Fig. 5):
linear velocity tracking, terrain level and total reward per iteration, from the runs' tensorboard logs."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, check_out_path
from legged_fault.sweep import METRICS
from legged_fault.tb_logs import read_scalars

PANELS = {"track_lin_vel": "(a) linear velocity tracking", "terrain_level": "(b) terrain level",
          "mean_reward": "(c) total reward"}


def curves_figure(runs: dict[str, dict[str, tuple[list[int], list[float]]]]) -> Figure:
    """One panel per metric, one line (one colour) per run: label -> its scalars."""
    fig = Figure(figsize=(13, 4.5), layout="constrained")
    lines = {}  # label -> a line of its colour, for the one legend below the panels
    for ax, (metric, title) in zip(fig.subplots(1, len(PANELS)), PANELS.items()):
        for k, (label, scalars) in enumerate(runs.items()):
            if METRICS[metric] in scalars:
                lines[label], = ax.plot(*scalars[METRICS[metric]], color=f"C{k}")
        ax.set(title=title, xlabel="iteration")
    fig.legend(list(lines.values()), list(lines), loc="outside lower center", ncols=min(len(lines), 3),
               fontsize="small")
    return fig


def plot_curves(run_dirs: list[str], out: str) -> Path:
    path = check_out_path("--out", out, (".png",))
    runs = {run: read_scalars(run) for run in run_dirs}
    tags = [METRICS[metric] for metric in PANELS]
    for run, scalars in runs.items():
        if not any(tag in scalars for tag in tags):
            raise ConfigError(f"run {run!r} logged none of {', '.join(tags)}")
    figure = curves_figure(runs)
    write_atomic(path, lambda f: figure.savefig(f, format="png", dpi=120))
    print(f"plot curves: {len(runs)} runs -> {path}")
    return path
