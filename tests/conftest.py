"""Shared fixtures: small simulators, and a Go1 whose trunk is held in the air."""

from __future__ import annotations

import re

import pytest

from legged_fault.envs.robot import GO1_XML, RobotCfg
from legged_fault.envs.simulator import SimCfg


@pytest.fixture
def held_robot(tmp_path) -> RobotCfg:
    """The Go1 with its trunk welded to the world 1 m up: the legs swing freely in the air."""
    xml = GO1_XML.read_text()
    xml = xml.replace('<body name="trunk" pos="0 0 0.34">', '<body name="trunk" pos="0 0 1.0">')
    xml = re.sub(r"</worldbody>", '</worldbody>\n  <equality><weld body1="trunk"/></equality>', xml, count=1)
    path = tmp_path / "go1_held.xml"
    path.write_text(xml)
    return RobotCfg(model_path=str(path), spawn_height=1.0)


def small_cfg(num_envs: int = 8, **kwargs) -> SimCfg:
    return SimCfg(num_envs=num_envs, threads=kwargs.pop("threads", 1), **kwargs)



@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """variant -> the final checkpoint of two tiny training iterations (episodes of 0.1 s, so the
    learning curves get points), trained at most once per test session."""
    from legged_fault.train import load_experiment, train

    finals = {}

    def checkpoint(variant: str = "dreamflex"):
        if variant not in finals:
            cfg = load_experiment("cpu", {
                "variant": variant, "task.sim.num_envs": 16, "task.sim.threads": 1, "task.terrain.preset": "flat",
                "task.episode_length": 0.1, "max_iterations": 2, "algorithm.num_steps_per_env": 8,
                "algorithm.model.actor_hidden_dims": (32, 32), "algorithm.model.critic_hidden_dims": (32, 32),
                "log_dir": str(tmp_path_factory.mktemp(f"tiny_{variant}")),
            })
            finals[variant] = train(cfg)[-1]
        return finals[variant]

    return checkpoint


@pytest.fixture(scope="session")
def tiny_checkpoint(tiny_run):
    """The DreamFLEX checkpoint the evaluation and export commands are tested on."""
    return tiny_run("dreamflex")
