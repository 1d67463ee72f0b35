"""The CPU backend: native MuJoCo stepped on every core by `mujoco.batch.Batch`.

Each env is one simulation of a persistent batch; its state row, per-env model fields
(friction, mass, gains) and MjData live inside the batch, and the tensors this class
exposes are zero-copy views of the batch's arrays. The PD law runs inside MuJoCo: each
joint's position servo has gain k Kp', bias -k Kp' q - k Kd' qdot and forcerange +-k limit,
with k = motor strength x torque scale, which equals k * clip(PD, +-limit) exactly the
paper's semantics for a weakened motor (clip(k x, k L) = k clip(x, L) for k >= 0). One
policy step is then one call of `decimation` substeps with no Python in between. `state()` gathers
the task's fields into one float32 buffer (pinned for a CUDA task) with one numpy copy per field.
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch

from legged_fault.envs.robot import JOINT_NAMES, LEGS
from legged_fault.envs.scene import build_model
from legged_fault.envs.simulator import STATE_WIDTH, SimCfg, Simulator, unpack_state

_ACC_STAGE = mujoco.mjtStage.mjSTAGE_ACC.value


def _t(array: np.ndarray) -> torch.Tensor:
    with warnings.catch_warnings():  # the batch's outputs are read-only; the tensors are only read
        warnings.simplefilter("ignore", UserWarning)
        return torch.from_numpy(array)


def _ids(env_ids: torch.Tensor) -> np.ndarray:
    return np.asarray(torch.as_tensor(env_ids).cpu(), dtype=np.int64)


def _np(x: torch.Tensor) -> np.ndarray:
    return np.asarray(torch.as_tensor(x).detach().cpu(), dtype=np.float64)


class MujocoCpuSimulator(Simulator):
    def __init__(self, cfg: SimCfg, terrain=None, seed: int = 0, pin_memory: bool = False):
        self.cfg = cfg
        self.model = build_model(cfg.robot, cfg.contact, terrain, cfg.timestep)
        self.num_envs = cfg.num_envs
        self.device = torch.device("cpu")
        self.decimation = cfg.decimation
        self.physics_dt = cfg.timestep
        # Not persistent (one MjData per thread, not per env): measured faster. The sensors then
        # describe, as mj_step defines, the state at the start of the last physics step, 5 ms
        # before qpos/qvel: foot positions, velocities, contact forces and torques all refer to
        # that one instant, so the reward terms built from them are coherent.
        self.batch = mjbatch.Batch(self.model, cfg.num_envs, nthread=cfg.threads)
        self._rng = np.random.default_rng(seed)
        m = self.model

        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._xfrc = self.batch.bind("xfrc_applied")
        sensordata = self.batch.bind("sensordata")
        self._actuator_force = self.batch.bind("actuator_force")

        def sensor(name: str) -> np.ndarray:
            s = m.sensor(name)
            return sensordata[:, s.adr[0] : s.adr[0] + s.dim[0]]

        self._foot_pos = _t(sensordata).narrow(1, int(m.sensor("FL_foot_pos").adr[0]), 12).view(-1, 4, 3)
        self._foot_vel = _t(sensordata).narrow(1, int(m.sensor("FL_foot_vel").adr[0]), 12).view(-1, 4, 3)
        self._contact_cols = [int(m.sensor(n).adr[0]) for n in ["trunk_touch"] + [f"{leg}_knee_touch" for leg in LEGS]]
        self._foot_touch_cols = [int(m.sensor(f"{leg}_foot_touch").adr[0]) for leg in LEGS]
        self._sensordata = _t(sensordata)
        self._imu_acc = _t(sensor("imu_acc"))
        for name, cols in (("foot", self._foot_touch_cols), ("contact", self._contact_cols)):
            assert cols == list(range(cols[0], cols[0] + len(cols))), f"{name} touch sensors must be adjacent"

        self._trunk = m.body("trunk").id
        self._foot_geoms = [m.geom(f"{leg}_foot").id for leg in LEGS]
        acts = [m.actuator(name).id for name in JOINT_NAMES]
        assert acts == list(range(12)), "actuators must follow JOINT_NAMES"
        self._torque_limit = np.asarray(cfg.robot.torque_limits)
        self._vel_limit = np.asarray(cfg.robot.velocity_limits)

        n = cfg.num_envs
        self._gainprm = self.batch.expand("actuator_gainprm")
        self._biasprm = self.batch.expand("actuator_biasprm")
        self._forcerange = self.batch.expand("actuator_forcerange")
        self._friction = self.batch.expand("geom_friction")
        self._mass = self.batch.expand("body_mass")
        self._ipos = self.batch.expand("body_ipos")
        self._nominal_mass = m.body_mass[self._trunk]
        self._nominal_ipos = m.body_ipos[self._trunk].copy()
        self._kp = np.empty((n, 1))
        self._kd = np.empty((n, 1))
        self._strength = np.empty((n, 1))
        self._torque_scale = np.ones((n, 12))
        self._target_low = np.full((n, 12), -np.inf)
        self._target_high = np.full((n, 12), np.inf)
        self._warnings = np.zeros(n, dtype=np.int64)
        self._unstable_now = np.zeros(n, dtype=bool)
        self._state = torch.empty(n, STATE_WIDTH, dtype=torch.float32, pin_memory=pin_memory)
        packed = unpack_state(self._state)
        sources = {"qpos": self._qpos, "qvel": self._qvel, "foot_pos": self._foot_pos, "foot_vel": self._foot_vel,
                   "foot_force": self.foot_force, "body_contact_force": self.body_contact_force,
                   "joint_torque": self._actuator_force, "joint_targets": self._ctrl, "unstable": self._unstable_now}
        self._gather = [(np.asarray(sources[name]), field.numpy()) for name, field in packed.items()]
        self.resample_physics(torch.arange(n))

        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        self._default_state = self.batch.state[0].copy()  # what mj_resetData leaves: time 0, no warm start
        qpos, qvel = self.standing_state(n)
        self.reset(torch.arange(n), qpos, qvel)

    # --- state views ---
    @property
    def qpos(self) -> torch.Tensor:
        return _t(self._qpos)

    @property
    def qvel(self) -> torch.Tensor:
        return _t(self._qvel)

    @property
    def foot_pos(self) -> torch.Tensor:
        return self._foot_pos

    @property
    def foot_vel(self) -> torch.Tensor:
        return self._foot_vel

    @property
    def foot_force(self) -> torch.Tensor:
        return self._sensordata[:, self._foot_touch_cols[0] : self._foot_touch_cols[-1] + 1]

    @property
    def body_contact_force(self) -> torch.Tensor:
        return self._sensordata[:, self._contact_cols[0] : self._contact_cols[-1] + 1]

    @property
    def imu_acc(self) -> torch.Tensor:
        return self._imu_acc

    @property
    def joint_torque(self) -> torch.Tensor:
        return _t(self._actuator_force)

    @property
    def joint_targets(self) -> torch.Tensor:
        return _t(self._ctrl)

    @property
    def torque_scale(self) -> torch.Tensor:
        return _t(self._torque_scale)

    def state(self) -> torch.Tensor:
        for source, target in self._gather:
            np.copyto(target, source)
        return self._state

    # --- commands ---
    def step(self, joint_targets: torch.Tensor) -> torch.Tensor:
        np.clip(_np(joint_targets), self._target_low, self._target_high, out=self._ctrl)
        if self.cfg.torque_speed_envelope:
            for _ in range(self.decimation):
                self._apply_envelope()
                self.batch.step(nstep=1)
        else:
            self.batch.step(nstep=self.decimation)
        self._unstable_now[:] = self._unstable()
        return torch.from_numpy(self._unstable_now.copy())

    def _unstable(self) -> np.ndarray:
        warnings = self.batch.warning[:, :, 1].sum(axis=1)
        flagged = warnings != self._warnings
        self._warnings = warnings
        speed = np.abs(self._qvel).max(axis=1)
        # NaN fails every comparison, so `not (speed <= max)` also catches it
        return flagged | ~(speed <= self.cfg.max_speed) | ~np.isfinite(self._qpos).all(axis=1)

    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        ids = _ids(env_ids)
        if ids.size == 0:
            return
        # the batch's own calls take sorted ids; numpy writes follow the caller's order
        sorted_ids = np.sort(ids)
        self.batch.state[ids] = self._default_state  # mj_resetData's state, without a call per env
        self._qpos[ids] = _np(qpos)
        self._qvel[ids] = _np(qvel)
        self._ctrl[ids] = np.clip(self._qpos[ids, 7:], self._target_low[ids], self._target_high[ids])
        self._xfrc[ids] = 0.0
        self.batch.forward(sorted_ids, stage=_ACC_STAGE)
        self._warnings[ids] = self.batch.warning[ids, :, 1].sum(axis=1)
        self._unstable_now[ids] = False

    def set_torque_scale(self, env_ids: torch.Tensor, scale: torch.Tensor) -> None:
        ids = _ids(env_ids)
        self._torque_scale[ids] = _np(scale)
        self._write_gains(ids)

    def set_target_bounds(self, env_ids: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> None:
        ids = _ids(env_ids)
        self._target_low[ids] = _np(low)
        self._target_high[ids] = _np(high)

    def set_push_force(self, force: torch.Tensor) -> None:
        self._xfrc[:, self._trunk, :3] = _np(force)

    def resample_physics(self, env_ids: torch.Tensor, seed: int | None = None) -> None:
        ids = _ids(env_ids)
        r, n = self.cfg.randomization, len(ids)
        rng = self._rng if seed is None else np.random.default_rng(seed)
        draw = lambda lo_hi, *shape: rng.uniform(lo_hi[0], lo_hi[1], (n, *shape))  # noqa: E731
        self._friction[ids[:, None], self._foot_geoms, 0] = draw(r.foot_friction, len(self._foot_geoms))
        self._mass[ids, self._trunk] = self._nominal_mass + draw(r.added_trunk_mass)
        self._ipos[ids, self._trunk] = self._nominal_ipos + draw(r.trunk_com_offset, 3)
        self._kp[ids] = self.cfg.robot.kp * draw(r.kp_factor, 1)
        self._kd[ids] = self.cfg.robot.kd * draw(r.kd_factor, 1)
        self._strength[ids] = draw(r.motor_strength, 1)
        self._write_gains(ids)
        # mass and CoM feed derived constants (subtree masses, inverse weights)
        self.batch.set_const(np.sort(ids))

    def _write_gains(self, ids: np.ndarray) -> None:
        k = self._strength[ids] * self._torque_scale[ids]
        self._gainprm[ids, :, 0] = k * self._kp[ids]
        self._biasprm[ids, :, 1] = -k * self._kp[ids]
        self._biasprm[ids, :, 2] = -k * self._kd[ids]
        if not self.cfg.torque_speed_envelope:
            self._forcerange[ids, :, 0] = -k * self._torque_limit
            self._forcerange[ids, :, 1] = k * self._torque_limit

    def _apply_envelope(self) -> None:
        """DC-motor torque-speed envelope: the available torque falls linearly to zero at v_max."""
        k = self._strength * self._torque_scale
        ratio = self._qvel[:, 6:] / self._vel_limit
        limit = self._torque_limit
        self._forcerange[:, :, 1] = k * np.clip(limit * (1.0 - ratio), -limit, limit)
        self._forcerange[:, :, 0] = k * np.clip(limit * (-1.0 - ratio), -limit, limit)

    def standing_state(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        qpos = torch.zeros(n, self.model.nq, dtype=torch.float64)
        qpos[:, 2] = self.cfg.robot.spawn_height
        qpos[:, 3] = 1.0
        qpos[:, 7:] = torch.tensor(self.cfg.robot.default_joint_pos, dtype=torch.float64)
        return qpos, torch.zeros(n, self.model.nv, dtype=torch.float64)
