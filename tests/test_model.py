"""The Go1 MJCF: masses, kinematics and limits as the published facts say."""

import mujoco
import numpy as np
import pytest

from legged_fault.envs.robot import GO1_XML, JOINT_NAMES, LEGS, RobotCfg

LINK_MASS = {"trunk": 5.204, "hip": 0.68, "thigh": 1.009, "calf": 0.195862}


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(GO1_XML))


def test_total_and_link_masses(model):
    assert model.body_mass.sum() == pytest.approx(12.743, rel=0.01)
    assert model.body("trunk").mass[0] == pytest.approx(LINK_MASS["trunk"], abs=1e-9)
    for leg in LEGS:
        for part in ("hip", "thigh", "calf"):
            assert model.body(f"{leg}_{part}").mass[0] == pytest.approx(LINK_MASS[part], abs=1e-9)


def test_feet_at_zero_angles(model):
    data = mujoco.MjData(model)
    data.qpos[7:] = 0.0
    mujoco.mj_kinematics(model, data)
    trunk = data.body("trunk").xpos
    signs = {"FL": (1, 1), "FR": (1, -1), "RL": (-1, 1), "RR": (-1, -1)}
    for leg, (sx, sy) in signs.items():
        foot = data.site(f"{leg}_foot").xpos - trunk
        np.testing.assert_allclose(foot, [0.1881 * sx, 0.1268 * sy, -0.426], atol=2e-3)


def test_joint_order_ranges_and_torque_limits(model):
    cfg = RobotCfg()
    ranges = {"hip": (-0.863, 0.863), "thigh": (-0.686, 4.501), "calf": (-2.818, -0.888)}
    for i, name in enumerate(JOINT_NAMES):
        joint = model.joint(f"{name}_joint")
        assert joint.qposadr[0] == 7 + i  # our joint order is the model's qpos order
        np.testing.assert_allclose(joint.range, ranges[name.split("_")[1]])
        np.testing.assert_allclose(model.actuator(name).forcerange, [-cfg.torque_limits[i], cfg.torque_limits[i]])
        assert joint.armature[0] == pytest.approx(0.01)


def test_robot_never_collides_with_itself(model):
    robot = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    colliding = [g for g in robot if model.geom_contype[g] or model.geom_conaffinity[g]]
    assert {model.geom(g).name for g in colliding} == (
        {"trunk"} | {f"{leg}_{p}" for leg in LEGS for p in ("knee", "foot")})
    for a in colliding:
        for b in colliding:
            assert not (model.geom_contype[a] & model.geom_conaffinity[b])


def test_foot_sites_cover_the_foot_spheres(model):
    for leg in LEGS:
        site, geom = model.site(f"{leg}_foot"), model.geom(f"{leg}_foot")
        assert site.bodyid[0] == geom.bodyid[0]
        np.testing.assert_allclose(site.pos, geom.pos)
        assert site.size[0] > geom.size[0]
