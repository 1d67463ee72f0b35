"""Fault-tolerant quadruped locomotion: batched MuJoCo Go1, FEMNet and PPO on rsl-rl."""

from importlib.resources import files
from pathlib import Path

__version__ = "0.1.0"

# the repository's top-level resources/ and experiments/, installed inside the package (setup.py)
RESOURCES = Path(str(files("legged_fault.resources")))
EXPERIMENTS = Path(str(files("legged_fault.experiments")))
