"""Fault-tolerant quadruped locomotion: batched MuJoCo Go1, FEMNet and PPO on rsl-rl."""

from pathlib import Path

__version__ = "0.1.0"

# resources/ sits beside the package in the repository (install with `pip install -e .`)
RESOURCES = Path(__file__).resolve().parent.parent / "resources"
