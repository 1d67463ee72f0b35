"""The fault-aware locomotion task (paper sections II-A, II-B) as an rsl-rl VecEnv.

One step: actions -> joint targets -> `decimation` physics steps -> task state -> rewards ->
terminations -> observations -> resets (curricula, new faults, commands, spawn).
Observation groups: `policy` o_t (45), `history` (H x 45, newest first), `privileged` (clean o_t,
v_t, f_t, d_t, height scan), and the estimator targets `base_lin_vel` (body frame, m/s) and
`fault` (the true f_t).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from legged_fault.config import ConfigError, check_device, check_positive
from legged_fault.envs import observations as obs_terms
from legged_fault.envs.commands import CommandCfg, VelocityCommands
from legged_fault.envs.disturbances import PushCfg, Pushes
from legged_fault.envs.faults import LOCKED, FaultCfg, FaultScenario, JointFaults
from legged_fault.envs.math_utils import rotation_matrix, yaw_quat
from legged_fault.envs.observations import History, ObservationCfg, ObservationGroup
from legged_fault.envs.rewards import TASK_TERMS, RewardCfg
from legged_fault.envs.simulator import PhysicsRandomizationCfg, SimCfg, make_simulator, unpack_state
from legged_fault.envs.symmetry import ColumnMirror, TaskMirror, joints, legs, vector
from legged_fault.envs.terrain import Terrain, TerrainCfg
from legged_fault.envs.terrain_curriculum import TerrainCurriculum

FOOT_RADIUS = 0.023  # m, the Go1's foot sphere


def training_randomization() -> PhysicsRandomizationCfg:
    """Domain randomisation commonly used for the Go1 (docs/task.md)."""
    return PhysicsRandomizationCfg(
        foot_friction=(0.2, 1.25), added_trunk_mass=(-1.0, 2.0), trunk_com_offset=(-0.02, 0.02),
        motor_strength=(0.9, 1.1), kp_factor=(0.9, 1.1), kd_factor=(0.9, 1.1),
    )


def task_sim() -> SimCfg:
    return SimCfg(randomization=training_randomization())


@dataclass
class TerminationCfg:
    contact_force: float = 1.0  # N on the trunk (or a knee, with knee_contact) ends the episode
    max_tilt: float = 1.0  # rad between the trunk's z axis and the vertical
    # a knee on the ground ends the episode too; false: only the trunk or the tilt does, as in
    # legged_gym's Go1 and A1, and rewards.terms.knee_collision can charge a knee contact instead
    knee_contact: bool = True


END_CAUSES = ("trunk", "knee", "tilt")  # what ended an episode early, in this order of precedence
EPISODE_KINDS = ("healthy", "locked", "weakened")  # an episode by its faults: none, a lock, weakened motors only


@dataclass
class TaskCfg:
    device: str = "cpu"
    seed: int = 0
    episode_length: float = 20.0  # s (DreamWaQ)
    action_scale: float = 0.25  # q_des = q_def + action_scale * a (legged_gym-style Go1)
    action_clip: float = 10.0
    action_latency: bool = False  # apply the previous step's action (sim-to-real)
    # the Go1's measured standing height and body-frame foot height at the default pose
    # (tests/test_task.py checks both against the simulator)
    base_height_target: float = 0.283  # m
    standing_foot_z: float = -0.26  # m
    spawn_xy_noise: float = 0.5  # m around the tile centre, inside its 2 m platform
    max_init_level: int = 0
    auto_reset: bool = True  # reset finished envs inside step (rsl-rl); the gymnasium adapter resets itself
    sim: SimCfg = field(default_factory=task_sim)
    terrain: TerrainCfg = field(default_factory=TerrainCfg)
    commands: CommandCfg = field(default_factory=CommandCfg)
    observations: ObservationCfg = field(default_factory=ObservationCfg)
    rewards: RewardCfg = field(default_factory=RewardCfg)
    faults: FaultCfg = field(default_factory=FaultCfg)
    pushes: PushCfg = field(default_factory=PushCfg)
    terminations: TerminationCfg = field(default_factory=TerminationCfg)

    def __post_init__(self) -> None:
        for name in ("episode_length", "action_scale", "action_clip"):
            check_positive(name, getattr(self, name))
        if self.device != "cpu" and not self.device.startswith("cuda"):
            raise ConfigError(f"device {self.device!r} is unknown; allowed: cpu, cuda, cuda:N")


class FaultLocomotionEnv(VecEnv):
    def __init__(self, cfg: TaskCfg):
        self.cfg = cfg
        self.device = check_device(cfg.device)
        self.terrain = Terrain(cfg.terrain)
        self.sim = make_simulator(cfg.sim, self.terrain, cfg.seed, pin_memory=self.device.type == "cuda")
        self.num_envs, self.num_actions = self.sim.num_envs, 12
        self.dt = self.sim.dt
        self.max_episode_length = int(round(cfg.episode_length / self.dt))
        n, dev = self.num_envs, self.device
        self._gen = torch.Generator(device=dev).manual_seed(cfg.seed)
        self.default_joint_pos = torch.tensor(cfg.sim.robot.default_joint_pos, device=dev)
        self.joint_ranges = torch.as_tensor(self.sim.model.jnt_range[1:], dtype=torch.float32, device=dev)
        self.hip_xy = torch.tensor(
            [[0.1881 * sx, 0.12675 * sy] for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1))], device=dev
        )  # each leg's vertical line at the default pose: hip joint x, thigh joint y (docs/go1.md)
        self.curriculum = TerrainCurriculum(self.terrain, n, cfg.max_init_level, cfg.seed, dev)
        self.commands = VelocityCommands(cfg.commands, n, dev, self._gen)
        self.faults = JointFaults(cfg.faults, self.sim, self.default_joint_pos, self.joint_ranges, self._gen)
        self.pushes = Pushes(cfg.pushes, n, dev, self._gen)
        self.scan_points = obs_terms.scan_grid(cfg.observations, dev)
        self._point_map = self._scan_point_map()
        self._cos_max_tilt = float(torch.cos(torch.tensor(cfg.terminations.max_tilt)))
        self.reward_names = list(cfg.rewards.terms)
        self._reward_dt = torch.tensor([t.weight * self.dt for t in cfg.rewards.terms.values()], device=dev)
        self._task_terms = torch.tensor([name in TASK_TERMS for name in self.reward_names], device=dev)
        self.task_reward_max = float(self._reward_dt[self._task_terms].sum())  # per step

        zeros = lambda *shape, **kw: torch.zeros(n, *shape, device=dev, **kw)  # noqa: E731
        self.actions, self.last_actions, self.last_last_actions = zeros(12), zeros(12), zeros(12)
        self.applied_actions = zeros(12)
        self.last_joint_vel = zeros(12)
        self.feet_air_time, self.last_contacts = zeros(4), zeros(4, dtype=torch.bool)
        self.episode_length_buf = zeros(dtype=torch.long)
        # the step each episode times out at: a full episode, but for a resumed run's first ones
        self.time_out_step = zeros(dtype=torch.long) + self.max_episode_length
        self.spawn_xy = zeros(2)
        self.episode_sums = zeros(len(self.reward_names))  # weighted, per term
        self.episode_lin_vel_error = zeros()  # sum over the episode's steps of |c_xy - v_xy|, m/s
        self.episode_outweighed = zeros()  # the episode's steps whose penalties outweigh the rest
        self.end_cause = zeros(dtype=torch.long) - 1  # of the last step: an index into END_CAUSES, -1 none
        self._unstable_resets = 0
        self._steps = 0
        self._inference = False  # whether the last step ran under torch.inference_mode (see reset_envs)
        self.history = History(n, cfg.observations.history_length, 45, dev)
        self._reset_envs(torch.arange(n, device=dev))
        self._refresh()
        ocfg = cfg.observations
        self._policy_obs = ObservationGroup(ocfg.policy, self, ocfg.noise_level)
        self._privileged_obs = ObservationGroup(ocfg.privileged, self, 0.0)
        self._obs = self._observe_all()
        self.history.fill(torch.arange(n, device=dev), self._obs["policy_now"])
        self._obs = self._groups(self._obs)

    # --- the task state, recomputed after every physics step ---
    def _sim_state(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The simulator's state (STATE_LAYOUT) of all envs or some rows on the task's device: its packed
        buffer crosses in one copy, a fresh tensor (the buffer is rewritten by the next call)."""
        packed = self.sim.state().to(self.device, copy=True)
        return unpack_state(packed if rows is None else packed[rows])

    def _step_sim(self, joint_targets: torch.Tensor) -> None:
        """One policy step of the simulator: the targets and the push forces cross host-ward in one copy."""
        host = torch.cat([joint_targets, self.pushes.force], 1).cpu()
        self.sim.set_push_force(host[:, 12:])
        self.sim.step(host[:, :12])

    def _kinematics(self, state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The trunk, joint and foot state of the envs in `state` (_sim_state), with the terrain height at
        the scan points (nearest grid samples), under the feet and under the trunk (exact)."""
        qpos, qvel, foot_pos = state["qpos"], state["qvel"], state["foot_pos"]
        base_pos = qpos[:, :3]
        rot = rotation_matrix(qpos[:, 3:7])
        # world -> body frame for the trunk velocity and the feet at once: v_body = R^T v, as rows v @ R
        body = torch.cat([qvel[:, None, :3], foot_pos - base_pos[:, None]], 1).bmm(rot)
        # one matrix product turns the scan grid with each trunk's heading, moves it to the trunk and
        # appends the feet and the trunk itself: x and y of every point the task needs a height for
        heading = torch.atan2(rot[:, 1, 0], rot[:, 0, 0])
        place = torch.cat([heading.cos()[:, None], heading.sin()[:, None], base_pos[:, :2],
                           foot_pos[..., :2].flatten(1)], 1)
        points = place.mm(self._point_map)
        p = self.scan_points.shape[0]
        scan = self.terrain.sample_at_xy(points[:, :p], points[:, p : 2 * p])
        # the feet and the trunk on the exact surface (the rewards use them)
        heights = self.terrain.height_at_xy(points[:, 2 * p : 2 * p + 5], points[:, 2 * p + 5 :])
        return {
            "base_pos": base_pos, "base_quat": qpos[:, 3:7],
            "base_lin_vel": body[:, 0],
            "base_ang_vel": qvel[:, 3:6],  # MuJoCo's free joint: already in the body frame
            "projected_gravity": -rot[:, 2],  # R^T (0, 0, -1)
            "joint_pos": qpos[:, 7:], "joint_vel": qvel[:, 6:],
            "foot_pos_body": body[:, 1:],
            "scan_heights": scan,
            "foot_height": foot_pos[..., 2] - heights[:, :4] - FOOT_RADIUS,
            "base_height": base_pos[:, 2] - heights[:, -1],
        }

    def _scan_point_map(self) -> torch.Tensor:
        """(12, 2 P + 10): [cos, sin, base x, base y, foot x, y x 4] -> x, y of the P scan points,
        then x, y of the 4 feet and the trunk."""
        px, py = self.scan_points[:, 0], self.scan_points[:, 1]
        p = len(px)
        m = torch.zeros(12, 2 * p + 10, device=self.device)
        scan_x, scan_y, extra_x, extra_y = m[:, :p], m[:, p : 2 * p], m[:, 2 * p : 2 * p + 5], m[:, 2 * p + 5 :]
        scan_x[0], scan_x[1], scan_y[0], scan_y[1] = px, -py, py, px  # x = c px - s py, y = s px + c py
        scan_x[2], scan_y[3] = 1.0, 1.0
        for foot in range(4):
            extra_x[4 + 2 * foot, foot], extra_y[5 + 2 * foot, foot] = 1.0, 1.0
        extra_x[2, 4], extra_y[3, 4] = 1.0, 1.0
        return m

    def _refresh(self) -> torch.Tensor:
        """Recompute the task state from the simulator after a step; returns the (N,) bool mask of the
        envs that went unstable in it."""
        state = self._sim_state()
        for name, value in self._kinematics(state).items():
            setattr(self, name, value)
        # joint_targets: q_des after a locked joint's clip
        for name in ("joint_torque", "joint_targets", "foot_vel", "foot_force", "body_contact_force"):
            setattr(self, name, state[name])
        faulty_leg = self.faults.vector.view(-1, 4, 3).any(-1)
        self.normal_legs = ~faulty_leg
        self.faulty_leg_joints = faulty_leg.repeat_interleave(3, dim=1).float()
        return state["unstable"] > 0

    def _refresh_rows(self, env_ids: torch.Tensor) -> None:
        """After resets: the observed state of the new episodes only (rewards wait for the next step)."""
        for name, value in self._kinematics(self._sim_state(env_ids)).items():
            getattr(self, name)[env_ids] = value

    def _update_contacts(self) -> torch.Tensor:
        contact = self.foot_force > 1.0
        contact_filt = contact | self.last_contacts  # MuJoCo contacts flicker on rough ground
        self.last_contacts = contact
        self.first_contact = (self.feet_air_time > 0) & contact_filt
        self.feet_air_time = self.feet_air_time + self.dt
        return contact_filt

    # --- VecEnv ---
    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        cfg = self.cfg
        self._inference = torch.is_inference_mode_enabled()
        self.last_last_actions, self.last_actions = self.last_actions, self.actions
        self.actions = actions.to(self.device).clamp(-cfg.action_clip, cfg.action_clip)
        applied = self.applied_actions if cfg.action_latency else self.actions
        self.applied_actions = self.actions
        self.last_joint_vel = self.joint_vel
        self.pushes.update(self.dt)
        self._step_sim(self.default_joint_pos + cfg.action_scale * applied)
        self.episode_length_buf += 1
        self._steps += 1
        unstable = self._refresh()
        self.faults.update(self.episode_length_buf * self.dt, self.joint_pos)
        self.commands.update(self.dt)
        contact_filt = self._update_contacts()
        time_outs = self.episode_length_buf >= self.time_out_step
        touching = self.body_contact_force > cfg.terminations.contact_force  # (N, 5): trunk, then the knees
        causes = torch.stack([touching[:, 0], touching[:, 1:].any(1) & cfg.terminations.knee_contact,
                              self.projected_gravity[:, 2] > -self._cos_max_tilt], 1)
        fell = causes.any(1)
        self.end_cause = torch.where(fell, causes.long().argmax(1), -1)  # index into END_CAUSES, -1: none
        dones = time_outs | fell | unstable
        rewards = self._rewards()
        self.episode_lin_vel_error += (self.commands.command[:, :2] - self.base_lin_vel[:, :2]).norm(dim=1)
        self.feet_air_time = self.feet_air_time * ~contact_filt
        self._unstable_resets += int(unstable.sum())

        observed = self._observe_all()
        extras = {"time_outs": time_outs, "terminal_obs": observed["policy_now"].clone()}
        done_ids = dones.nonzero().flatten()
        if cfg.auto_reset and len(done_ids):
            extras["log"] = self._reset_envs(done_ids)
            self._refresh_rows(done_ids)
            again = self._observe_all(done_ids)
            for key in observed:
                observed[key][done_ids] = again[key]
        self.history.push(observed["policy_now"])
        if cfg.auto_reset and len(done_ids):
            self.history.fill(done_ids, observed["policy_now"][done_ids])
        if self._steps % cfg.faults.update_interval == 0:
            self.faults.curriculum.update()
        self._obs = self._groups(observed)
        return self._obs, rewards, dones.long(), extras

    def _rewards(self) -> torch.Tensor:
        cfg = self.cfg.rewards
        values = torch.stack([term.func(self, **term.params) for term in cfg.terms.values()], 1)
        values.mul_(self._reward_dt)
        self.episode_sums += values
        total = values.sum(1)
        self.episode_outweighed += total < 0  # the steps the clip pays 0, whatever their penalties
        return total.clamp(min=0.0)  # legged_gym's only_positive_rewards

    def _observe_all(self, rows: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Every observation group of all envs, or of some rows."""
        clean, noisy = self._policy_obs(self, rows, self._gen if self.cfg.observations.noise else None)
        every = slice(None) if rows is None else rows
        return {
            "policy_now": noisy,
            "privileged": torch.cat([clean, self._privileged_obs(self, rows)[0]], dim=1),
            "base_lin_vel": self.base_lin_vel[every].clone(),
            "fault": self.faults.vector[every],
        }

    @cached_property
    def mirror(self) -> TaskMirror:
        """Every observation group and the actions under the left-right mirror (envs/symmetry.py)."""
        policy = self._policy_obs.mirror(self)
        obs = {"policy": policy, "history": ColumnMirror.concat([policy] * self.cfg.observations.history_length),
               "privileged": ColumnMirror.concat([policy, self._privileged_obs.mirror(self)]),
               "base_lin_vel": vector(self), "fault": legs(self)}
        return TaskMirror(obs, joints(self))

    def _groups(self, observed: dict[str, torch.Tensor]) -> TensorDict:
        groups = {
            "policy": observed["policy_now"],
            "history": self.history.flat(),
            "privileged": observed["privileged"],
            "base_lin_vel": observed["base_lin_vel"],
            "fault": observed["fault"],
        }
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    # --- resets and curricula ---
    def reset_envs(self, env_ids: torch.Tensor) -> dict:
        """Reset some envs now (outside step); returns the finished episodes' log.

        Only the reset rows change: the other envs keep the observation (and its noise) that
        step() gave them, so their history still starts with it; returned tensors stay untouched.
        """
        # rsl-rl steps the env under torch.inference_mode(); the tensors step() made then can only be
        # written in place in that mode, so a reset runs in the mode of the last step
        with torch.inference_mode(self._inference):
            env_ids = env_ids.to(self.device)
            log = self._reset_envs(env_ids)
            self._refresh_rows(env_ids)
            fresh = self._observe_all(env_ids)
            previous = self._obs
            observed = {"policy_now": previous["policy"], "privileged": previous["privileged"],
                        "base_lin_vel": previous["base_lin_vel"], "fault": previous["fault"]}
            observed = {key: value.index_put((env_ids,), fresh[key]) for key, value in observed.items()}
            self.history.fill(env_ids, fresh["policy_now"])
            self._obs = self._groups(observed)
            return log

    def _reset_envs(self, env_ids: torch.Tensor) -> dict:
        """Start new episodes for env_ids; the caller refreshes the task state afterwards."""
        n = len(env_ids)
        log = {}
        if self._steps > 0:
            log = self._episode_log(env_ids)
            walked = (self.base_pos[env_ids, :2] - self.spawn_xy[env_ids]).norm(dim=1)
            commanded = self.commands.command[env_ids, :2].norm(dim=1) * self.episode_length_buf[env_ids] * self.dt
            if not self.terrain.is_flat:
                self.curriculum.update(env_ids, walked, commanded)
            allotted = self.time_out_step[env_ids]
            fell = self.episode_length_buf[env_ids] < allotted  # ended before its time-out
            task = self.episode_sums[env_ids][:, self._task_terms].sum(1)
            score = task / (self.task_reward_max * allotted)
            self.faults.curriculum.record(self.faults.kind[env_ids], fell, score, self.faults.drawn_level[env_ids])
        u = torch.rand(n, 3, device=self.device, generator=self._gen)
        self.commands.resample(env_ids)
        self.pushes.reset(env_ids)  # the simulator takes the forces with the next step's targets
        self.faults.sample(env_ids)
        origin = self.curriculum.origins(env_ids)
        qpos, qvel = self.sim.standing_state(n)
        xy = origin[:, :2] + self.cfg.spawn_xy_noise * (2 * u[:, :2] - 1)
        # one copy host-ward: the ids (exact as floats) and the spawn x, y, height and heading
        spawn = torch.cat([env_ids[:, None], xy, origin[:, 2:3], yaw_quat(2 * torch.pi * u[:, 2])], 1).double().cpu()
        qpos[:, :2] = spawn[:, 1:3]
        qpos[:, 2] += spawn[:, 3]
        qpos[:, 3:7] = spawn[:, 4:]
        self.sim.reset(spawn[:, 0].long(), qpos, qvel)
        self.spawn_xy[env_ids] = xy
        for buffer in (self.actions, self.last_actions, self.last_last_actions, self.applied_actions,
                       self.feet_air_time):
            buffer[env_ids] = 0.0
        self.last_contacts[env_ids] = False
        self.episode_length_buf[env_ids] = 0
        self.time_out_step[env_ids] = self.max_episode_length
        self.episode_sums[env_ids] = 0.0
        self.episode_lin_vel_error[env_ids] = 0.0
        self.episode_outweighed[env_ids] = 0.0
        # a `hold` lock that sets in now takes the spawn pose, the default one (standing_state)
        self.faults.update(self.episode_length_buf * self.dt, self.default_joint_pos.expand(self.num_envs, 12))
        self.last_joint_vel[env_ids] = 0.0
        return log

    def _episode_log(self, env_ids: torch.Tensor) -> dict:
        length = self.episode_length_buf[env_ids].clamp(min=1).float()
        sums = self.episode_sums[env_ids]
        # per second of a full episode, as legged_gym logs them
        means = (sums.mean(0) / self.cfg.episode_length).tolist()
        log = {f"Episode_Reward/{name}": value for name, value in zip(self.reward_names, means)}
        levels = self.curriculum.levels.float()
        log["Curriculum/terrain_level"] = levels.mean()
        faulty = self.faults.faulty
        log["Curriculum/terrain_level_faulty"] = levels[faulty].mean() if faulty.any() else levels.new_tensor(0.0)
        cur = self.faults.curriculum
        log["Curriculum/fault_q_range"] = (cur.q_high - cur.q_low).mean()
        log["Curriculum/fault_k_low"] = cur.k_low.clone()
        log["Curriculum/fault_success"] = cur.success()
        log["Faults/faulty_fraction"] = faulty.float().mean()
        can_fail = cur.joint_weights > 0
        rates, shortfalls = cur.fall_rates()[:, can_fail], cur.shortfalls()[:, can_fail]
        log["Faults/fall_rate_locked"], log["Faults/fall_rate_weakened"] = rates[0].mean(), rates[1].mean()
        log["Faults/shortfall_locked"], log["Faults/shortfall_weakened"] = shortfalls[0].mean(), shortfalls[1].mean()
        # the share of each kind's ended episodes that each cause ended (a fall's cause; the rest timed out)
        episode_kind = torch.where((self.faults.kind[env_ids] == LOCKED).any(1), 1,
                                   torch.where(self.faults.faulty[env_ids], 2, 0))
        cause = self.end_cause[env_ids]
        for k, kind_name in enumerate(EPISODE_KINDS):
            of_kind = episode_kind == k
            if of_kind.any():
                for c, cause_name in enumerate(END_CAUSES):
                    log[f"Terminations/{cause_name}_{kind_name}"] = (cause[of_kind] == c).float().mean()
        log["Env/unstable_resets"] = torch.tensor(float(self._unstable_resets))
        log["Episode/lin_vel_error"] = (self.episode_lin_vel_error[env_ids] / length).mean()  # per-step mean
        log["Episode/outweighed_share"] = (self.episode_outweighed[env_ids] / length).mean()
        self._unstable_resets = 0
        return log

    def replicate(self, block: int) -> None:
        """Evaluation: reset the envs in blocks of `block`, each block's draws seeded anew from
        cfg.seed, so that every block starts with the same physics, terrain tiles, spawn state and
        first observation (as many envs of a task of their own would draw)."""
        if block < 1 or self.num_envs % block:
            raise ValueError(f"{self.num_envs} envs do not split into blocks of {block}")
        for start in range(0, self.num_envs, block):
            ids = torch.arange(start, start + block, device=self.device)
            self.sim.resample_physics(ids.cpu(), seed=self.cfg.seed)
            self.curriculum.place(ids, self.cfg.max_init_level, self.cfg.seed)
            self._gen.manual_seed(self.cfg.seed)
            self.reset_envs(ids)

    def force_faults(self, scenario: FaultScenario | None, env_ids: torch.Tensor | None = None) -> None:
        """Evaluation: envs (default all) get `scenario` at their resets (None: sample as in training)."""
        self.faults.force(scenario, None if env_ids is None else env_ids.to(self.device))

    def inject_faults(self, scenario: FaultScenario, env_ids: torch.Tensor | None = None) -> None:
        """Set `scenario` in now on running envs (default all), mid-episode: the viewer's fault key.
        Resets afterwards draw their faults as before (force_faults)."""
        ids = torch.arange(self.num_envs, device=self.device) if env_ids is None else env_ids.to(self.device)
        self.faults.inject(ids, scenario, self.joint_pos)

    def state_dict(self) -> dict:
        """Curricula and schedule state, and how far each episode had run, for checkpoints."""
        return {"terrain": self.curriculum.state_dict(), "failure": self.faults.curriculum.state_dict(),
                "steps": self._steps, "episode_steps": self.episode_length_buf.clone()}

    def load_state_dict(self, state: dict) -> None:
        """Resume the curricula. The robots start afresh, all at once: each first episode times out
        when the saved one would have (or, without it, after a uniform draw), so that time-outs stay
        spread over the iterations as in the stopped run, not all at one step per episode length."""
        # older checkpoints hold the present levels alone
        self.curriculum.load_state_dict(state.get("terrain") or {"level": state["terrain_level"]})
        self.faults.curriculum.load_state_dict(state["failure"])
        self._steps = state["steps"]
        elapsed = state.get("episode_steps")
        if elapsed is None or len(elapsed) != self.num_envs:  # older checkpoints, another number of envs
            elapsed = torch.randint(self.max_episode_length, (self.num_envs,), device=self.device, generator=self._gen)
        self.time_out_step = (self.max_episode_length - elapsed.to(self.device)).clamp(min=1)


