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
