"""`legged-fault plot curves`: the learning curves of several runs in one figure (paper Fig. 5):
linear velocity tracking, terrain level and total reward per iteration, from the runs' tensorboard
logs, or any other logged tags instead. With `by_variant`, the runs of one variant (its seeds) make
one line, their mean, in a band from the lowest of them to the highest: with the two or three seeds
of a sweep, a 95% interval (4.3-12.7 standard errors wide) would hide the lines, so the tables keep
the intervals and the figure shows the seeds' spread."""

from __future__ import annotations

from pathlib import Path

import yaml
from matplotlib.figure import Figure

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, check_out_path
from legged_fault.sweep import METRICS
from legged_fault.tb_logs import read_scalars

# Fig. 5's panels: tensorboard tag -> title
FIG5_PANELS = {METRICS[metric]: title for metric, title in (
    ("track_lin_vel", "(a) linear velocity tracking"), ("terrain_level", "(b) terrain level"),
    ("mean_reward", "(c) total reward"))}
Scalars = dict[str, tuple[list[int], list[float]]]


def mean_band(runs: list[Scalars], tag: str) -> tuple[list[int], list[float], list[float], list[float]] | None:
    """The mean of `tag` over the runs that logged it, at each iteration all of them logged, with the
    lowest and the highest run there; None where no run logged it."""
    series = [dict(zip(*scalars[tag], strict=True)) for scalars in runs if tag in scalars]
    if not series:
        return None
    iterations = sorted(set.intersection(*(set(s) for s in series)))
    values = [[s[it] for s in series] for it in iterations]
    return iterations, [sum(v) / len(v) for v in values], [min(v) for v in values], [max(v) for v in values]


def curves_figure(runs: dict[str, list[Scalars]], panels: dict[str, str] = FIG5_PANELS) -> Figure:
    """One panel per tag of `panels` (tag -> title), one line (one colour) per label: the mean over
    its runs, in the band of their spread where it has several."""
    fig = Figure(figsize=(4.3 * len(panels) + 0.1, 4.5), layout="constrained")
    lines = {}  # label -> a line of its colour, for the one legend below the panels
    for ax, (tag, title) in zip(fig.subplots(1, len(panels), squeeze=False)[0], panels.items()):
        for k, (label, members) in enumerate(runs.items()):
            band = mean_band(members, tag)
            if band is None:
                continue
            iterations, means, lows, highs = band
            lines[label], = ax.plot(iterations, means, color=f"C{k}")
            if len(members) > 1:
                ax.fill_between(iterations, lows, highs, color=f"C{k}", alpha=0.2, linewidth=0)
        ax.set(title=title, xlabel="iteration")
    fig.legend(list(lines.values()), list(lines), loc="outside lower center", ncols=min(len(lines), 3),
               fontsize="small")
    return fig


def run_variant(run: str) -> str:
    """The variant a `legged-fault train` run folder trained, from its config.yaml."""
    config = Path(run) / "config.yaml"
    variant = (yaml.safe_load(config.read_text()) or {}).get("variant") if config.is_file() else None
    if not isinstance(variant, str):
        raise ConfigError(f"run {run!r} has no config.yaml naming its variant: --by-variant groups the runs by it")
    return variant


def group_runs(run_dirs: list[str], by_variant: bool) -> dict[str, list[str]]:
    """label -> its run folders: each run alone, or the runs of each variant together."""
    groups: dict[str, list[str]] = {}
    for run in run_dirs:
        groups.setdefault(run_variant(run) if by_variant else run, []).append(run)
    if not by_variant:
        return groups
    return {f"{variant} ({len(runs)} run{'s' * (len(runs) > 1)})": runs for variant, runs in groups.items()}


def plot_curves(run_dirs: list[str], out: str, by_variant: bool = False, tags: list[str] | None = None) -> Path:
    """The figure of Fig. 5's panels, or of `tags` (tensorboard tags, e.g. Curriculum/fault_k_low)."""
    path = check_out_path("--out", out, (".png",))
    groups = group_runs(run_dirs, by_variant)
    scalars = {run: read_scalars(run) for run in run_dirs}
    panels = {tag: tag for tag in tags} if tags else FIG5_PANELS
    for run, logged in scalars.items():
        if not any(tag in logged for tag in panels):
            known = ", ".join(sorted(logged)[:8])
            raise ConfigError(f"run {run!r} logged none of {', '.join(panels)}; it logged {known}, ...")
    figure = curves_figure({label: [scalars[run] for run in runs] for label, runs in groups.items()}, panels)
    write_atomic(path, lambda f: figure.savefig(f, format="png", dpi=120))
    lines = f"{len(groups)} line{'s' * (len(groups) != 1)}"
    print(f"plot curves: {len(run_dirs)} run{'s' * (len(run_dirs) != 1)} in {lines} -> {path}")
    return path
