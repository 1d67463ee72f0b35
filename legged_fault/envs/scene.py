"""Compose the MuJoCo model: the Go1 MJCF, its configured dynamics, and a terrain."""

from __future__ import annotations

import mujoco

from legged_fault.config import ConfigError
from legged_fault.envs.robot import JOINT_NAMES, RobotCfg
from legged_fault.envs.simulator import ContactCfg

ROBOT_GEOMS = ("trunk",) + tuple(f"{leg}_{part}" for leg in ("FL", "FR", "RL", "RR") for part in ("knee", "foot"))


def load_robot_spec(robot: RobotCfg) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(robot.model_path)
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"cannot load robot model {robot.model_path!r}: {first}") from None


def build_model(robot: RobotCfg, contact: ContactCfg, terrain=None, timestep: float = 0.005) -> mujoco.MjModel:
    """The robot with the config's joint dynamics, PD gains, limits and contact settings.

    `terrain` is anything with `add_to_spec(spec)` (legged_fault.envs.terrain.Terrain);
    None gives a flat plane.
    """
    spec = load_robot_spec(robot)
    spec.option.timestep = timestep
    spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{contact.cone.upper()}")
    spec.option.impratio = contact.impratio
    for i, name in enumerate(JOINT_NAMES):
        joint = spec.joint(f"{name}_joint")
        joint.armature, joint.frictionloss = robot.armature, robot.frictionloss
        joint.damping[0] = robot.damping  # the rest of the vector: higher-order damping terms
        act = spec.actuator(name)
        act.gainprm[0] = robot.kp
        act.biasprm[:3] = [0.0, -robot.kp, -robot.kd]
        act.forcerange = [-robot.torque_limits[i], robot.torque_limits[i]]
    for name in ROBOT_GEOMS:
        spec.geom(name).condim = contact.condim
    if terrain is None:
        spec.worldbody.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                                contype=0, conaffinity=1)
    else:
        terrain.add_to_spec(spec)
    spec.geom("terrain").condim = contact.condim
    return spec.compile()
