"""`legged-fault play`: watch a checkpoint walk.

`--rerun OUT.rrd` writes a rerun recording to open offline (`rerun OUT.rrd`): the terrain around
the robots' paths as a mesh, every robot body's pose per step, and per robot the foot contact
forces, commanded / actual / estimated velocity, and the true / estimated fault vector as time
series. `--viewer` opens MuJoCo's interactive viewer on env 0 (needs a display): arrow keys
change the command, F sets the `--fault` scenario in at once, mid-walk, C repairs every joint
(`handle_key`, tested without a display).
"""

from __future__ import annotations

import math
import os
import sys
import time
import uuid

import mujoco
import numpy as np
import rerun as rr
from matplotlib import colormaps

from legged_fault.atomic_io import write_atomic
from legged_fault.config import ConfigError, check_out_path
from legged_fault.envs.commands import parse_command
from legged_fault.envs.faults import FaultScenario
from legged_fault.envs.locomotion_env import FaultLocomotionEnv
from legged_fault.envs.robot import JOINT_NAMES, LEGS
from legged_fault.envs.scene import load_robot_spec
from legged_fault.envs.terrain import Terrain
from legged_fault.evaluation.protocol import eval_task, rollout_checkpoint, scenario
from legged_fault.rollout import build_env
from legged_fault.runners.policy_io import history_frames, load_policy, read_policy_checkpoint

VISUAL_GROUP = 1  # the MJCF's visual geoms; the feet (collision spheres) are drawn as well
MESH_VERTICES = 250_000  # terrain samples in a recording, at most (a few MB)
MARGIN = 2.0  # m of terrain around the robots' paths


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo stores quaternions w x y z, rerun x y z w."""
    return wxyz[..., [1, 2, 3, 0]]


def body_poses(model: mujoco.MjModel, arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T, N, B, 3) and quaternions (T, N, B, 4, w x y z) of every body but the world,
    by forward kinematics of the recorded trunk pose and joint angles."""
    qpos = np.concatenate([arrays["base_pos"], arrays["base_quat"], arrays["joint_pos"]], axis=-1)
    data = mujoco.MjData(model)
    pos = np.empty((*qpos.shape[:2], model.nbody - 1, 3))
    quat = np.empty((*qpos.shape[:2], model.nbody - 1, 4))
    for t, i in np.ndindex(*qpos.shape[:2]):
        data.qpos[:] = qpos[t, i]
        mujoco.mj_kinematics(model, data)
        pos[t, i], quat[t, i] = data.xpos[1:], data.xquat[1:]
    return pos, quat


def geom_shape(model: mujoco.MjModel, g: int):
    """The rerun archetype of one MuJoCo geom, placed in its body's frame (None: a type not drawn)."""
    size, pos, quat = model.geom_size[g], model.geom_pos[g], model.geom_quat[g]
    style = {"colors": [(model.geom_rgba[g] * 255).astype(np.uint8)], "fill_mode": rr.components.FillMode.Solid}
    kind = mujoco.mjtGeom(model.geom_type[g])
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], centers=[pos], quaternions=[_xyzw(quat)], **style)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:  # MuJoCo: centred on pos; rerun: from its translation along +z
        start = np.empty(3)
        mujoco.mju_rotVecQuat(start, np.array([0.0, 0.0, -size[1]]), quat)
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[pos + start],
                             quaternions=[_xyzw(quat)], **style)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], centers=[pos], quaternions=[_xyzw(quat)], **style)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], centers=[pos], **style)
    return None


def terrain_mesh(terrain: Terrain, base_pos: np.ndarray) -> rr.Mesh3D:
    """The terrain under the robots' paths, decimated to at most MESH_VERTICES samples and coloured
    by height (the relief reads without lighting)."""
    xy = base_pos[..., :2].reshape(-1, 2)
    low, high = xy.min(0) - MARGIN, xy.max(0) + MARGIN
    samples = np.prod((high - low) / terrain.horizontal_scale + 1)
    mesh = terrain.to_trimesh((*low, *high), stride=max(1, math.ceil(math.sqrt(samples / MESH_VERTICES))))
    z = mesh.vertices[:, 2]
    shade = (z - z.min()) / max(float(np.ptp(z)), 1e-6)
    colors = colormaps["gist_earth"](0.3 + 0.5 * shade)
    return rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces,
                     vertex_colors=(colors * 255).astype(np.uint8))


def time_series(arrays: dict[str, np.ndarray]) -> dict[str, tuple[list[str], np.ndarray]]:
    """Plot entity -> (series names, values (T, N, k)) of a rollout."""
    velocity = [arrays["command"][..., :2], arrays["base_lin_vel"][..., :2]]
    names = ["command vx", "command vy", "vx", "vy"]
    if "lin_vel_estimate" in arrays:
        velocity.append(arrays["lin_vel_estimate"][..., :2])
        names += ["estimated vx", "estimated vy"]
    series = {"velocity": (names, np.concatenate(velocity, axis=-1)),
              "foot_contact_force": (list(LEGS), arrays["foot_contact_force"]),
              "fault/true": (list(JOINT_NAMES), arrays["fault"])}
    if "fault_estimate" in arrays:
        series["fault/estimate"] = (list(JOINT_NAMES), arrays["fault_estimate"])
    return series


def recording(env: FaultLocomotionEnv, arrays: dict[str, np.ndarray]) -> bytes:
    """The .rrd bytes of a rollout (legged_fault.rollout's arrays): static shapes and terrain, and
    every frame's poses and plot values sent as columns."""
    rec = rr.RecordingStream("legged_fault", recording_id=uuid.uuid4())
    stream = rr.binary_stream(recording=rec)
    log = lambda path, archetype: rr.log(path, archetype, static=True, recording=rec)  # noqa: E731
    times = [rr.TimeColumn("step", sequence=np.arange(len(arrays["time"]))),
             rr.TimeColumn("sim_time", duration=arrays["time"])]
    send = lambda path, columns: rr.send_columns(path, indexes=times, columns=columns, recording=rec)  # noqa: E731
    model = load_robot_spec(env.cfg.sim.robot).compile()  # the robot alone: its kinematics and shapes
    pos, quat = body_poses(model, arrays)
    shapes = {g: geom_shape(model, g) for g in range(model.ngeom)
              if model.geom_group[g] == VISUAL_GROUP or model.geom(g).name.endswith("_foot")}
    series = time_series(arrays)
    log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
    log("world/terrain", terrain_mesh(env.terrain, arrays["base_pos"]))
    for i in range(env.num_envs):
        robot = f"world/robot_{i}"
        for b in range(1, model.nbody):
            send(f"{robot}/{model.body(b).name}",
                 rr.Transform3D.columns(translation=pos[:, i, b - 1], quaternion=_xyzw(quat[:, i, b - 1])))
        for g, shape in shapes.items():
            if shape is not None:
                log(f"{robot}/{model.body(model.geom_bodyid[g]).name}/geom_{g}", shape)
        for name, (names, values) in series.items():
            log(f"plots/robot_{i}/{name}", rr.SeriesLines(names=names))
            send(f"plots/robot_{i}/{name}", rr.Scalars.columns(scalars=values[:, i]))
    data = stream.read(flush=True)
    rec.disconnect()
    return data


def check_display() -> None:
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ConfigError("--viewer needs a display and DISPLAY is not set; record with --rerun OUT.rrd instead "
                          "and open it with `rerun OUT.rrd`")


COMMAND_KEYS = {265: (0, 0.1), 264: (0, -0.1), 263: (2, 0.2), 262: (2, -0.2)}  # GLFW arrows: vx, yaw rate


def handle_key(env: FaultLocomotionEnv, key: int, command: list[float], inject: FaultScenario) -> None:
    """A viewer key, between steps: arrows change the command (vx, yaw rate), F sets the fault
    scenario in now, mid-walk, C repairs every joint."""
    if key in COMMAND_KEYS:
        index, delta = COMMAND_KEYS[key]
        command[index] = round(command[index] + delta, 2)
        env.commands.fix(tuple(command))
    elif key in (ord("F"), ord("C")):
        env.inject_faults(inject if key == ord("F") else FaultScenario())


def watch(env: FaultLocomotionEnv, policy, inject: FaultScenario) -> None:
    """MuJoCo's viewer on env 0 at the control rate until it is closed; the keys act between steps."""
    import mujoco.viewer

    model, data = env.sim.model, mujoco.MjData(env.sim.model)
    command = env.commands.command[0].tolist()
    pressed: list[int] = []  # key codes from the viewer's thread, handled here between steps
    with mujoco.viewer.launch_passive(model, data, key_callback=pressed.append) as viewer:
        obs = env.get_observations()
        while viewer.is_running():
            started = time.perf_counter()
            while pressed:
                handle_key(env, pressed.pop(0), command, inject)
                print(f"play: command {command}, faulty joints {env.faults.vector[0].nonzero().flatten().tolist()}",
                      file=sys.stderr)
            obs, _, _, _ = env.step(policy.act(obs))
            data.qpos[:] = env.sim.qpos[0].numpy()
            mujoco.mj_forward(model, data)
            viewer.sync()
            time.sleep(max(0.0, env.dt - (time.perf_counter() - started)))


def play(checkpoint: str, rerun_out: str | None = None, viewer: bool = False, num_envs: int = 1,
         seconds: float = 10.0, faults: list[str] | None = None, onset: float = 0.0, command: str = "1.0,0,0",
         terrain: str = "flat", seed: int = 0, overrides: list[str] | None = None) -> None:
    if bool(rerun_out) == viewer:
        raise ConfigError("play needs exactly one of --rerun OUT.rrd (a recording) and --viewer (interactive)")
    path = check_out_path("--rerun", rerun_out, (".rrd",)) if rerun_out else None
    if viewer:
        check_display()
    ckpt = read_policy_checkpoint(checkpoint)
    velocity = parse_command(command)
    cfg = eval_task(history_frames(ckpt), num_envs, terrain, seconds, seed, overrides)
    forced = scenario(faults or ["none"], onset, cfg)
    if viewer:
        env = build_env(cfg, [forced], velocity)
        inject = scenario(faults or ["FR_calf:locked"], 0.0, cfg)
        watch(env, load_policy(checkpoint, env, ckpt=ckpt), inject)
        return
    env, (arrays,) = rollout_checkpoint(checkpoint, ckpt, cfg, [forced], velocity, seconds)
    data = recording(env, arrays)
    write_atomic(path, lambda f: f.write(data))
    print(f"play: {len(arrays['time'])} steps x {num_envs} envs -> {path} ({len(data) / 1e6:.1f} MB)")
