"""Joint faults (paper section II-B): locked joints, weakened motors, and the failure curriculum.

A locked joint clips q_des to q_cen +- q_thr, so the PD holds it near q_cen (under load it
deflects, as a real brake-locked servo does); a weakened motor scales its torque by k_tau
after the limit clip. Both act through the simulator's target bounds and torque scales.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from legged_fault.config import ConfigError, check_positive, check_share, named_weights
from legged_fault.envs.robot import JOINT_NAMES, joint_index

FAULT_KINDS = ("locked", "weakened")
HEALTHY, LOCKED, WEAKENED = 0, 1, 2


@dataclass
class FaultCfg:
    fault_probability: float = 0.5  # paper: each env normal or faulty
    locked_probability: float = 0.5  # of a faulty joint; the rest are weakened motors
    lock_threshold: float = 0.05  # q_thr, rad (paper)
    max_faulty_joints: int = 1  # paper: 1; more faults several joints of an env at once
    onset: tuple[float, float] = (0.0, 0.0)  # s after reset, uniform; (0, 0): faulty from the start (paper)
    # failure curriculum (paper): q_cen ~ U(q_L, q_U), k_tau ~ U(k_L, k_max), widened when the faulty
    # episodes drawn from the present ranges earn, on average, this share of the task reward a
    # full episode can earn (a fall forgoes the rest of its episode's reward)
    curriculum: bool = True
    delta_q: float = 0.05  # rad
    delta_k: float = 0.0125
    k_max: float = 0.25
    reward_threshold: float = 0.6
    update_interval: int = 24  # policy steps between updates: one rsl-rl iteration at its default
    # beyond the paper: this share of the envs draws its weakened motors' k_tau from U(0, k_max)
    # whatever the curriculum's k_L, so limp motors are trained on from the start; those motors do
    # not judge the curriculum
    full_k_range_share: float = 0.0
    # relative weight of each joint in the faulty-joint draw, in JOINT_NAMES order (or a dict by joint
    # name, the rest 0): 0 keeps a joint healthy, e.g. a study of one leg's faults
    joint_weights: tuple[float, ...] | dict[str, float] = (1.0,) * 12

    def __post_init__(self) -> None:
        self.joint_weights = named_weights("faults.joint_weights", self.joint_weights, JOINT_NAMES, "joint",
                                           joint_index)
        can_fail = sum(w > 0 for w in self.joint_weights)
        if self.max_faulty_joints > can_fail:
            raise ConfigError(f"faults.max_faulty_joints {self.max_faulty_joints} is more than the {can_fail} "
                              "joints faults.joint_weights lets fail")
        for name in ("fault_probability", "locked_probability", "full_k_range_share", "k_max"):
            check_share(f"faults.{name}", getattr(self, name))
        if not 1 <= self.max_faulty_joints <= len(JOINT_NAMES):
            raise ConfigError(f"faults.max_faulty_joints must be in 1..{len(JOINT_NAMES)}, "
                              f"got {self.max_faulty_joints}")
        if not 0.0 <= self.onset[0] <= self.onset[1]:
            raise ConfigError(f"faults.onset must be (min, max) with 0 <= min <= max, got {self.onset}")
        for name in ("lock_threshold", "update_interval"):
            check_positive(f"faults.{name}", getattr(self, name))


@dataclass(frozen=True)
class JointFault:
    """One forced fault: `value` is q_cen (locked; None = default angle, "hold" = angle at onset) or k_tau."""

    joint: int
    kind: str
    value: float | str | None = None


@dataclass
class FaultScenario:
    faults: list[JointFault] = field(default_factory=list)  # empty: no fault
    onset: float = 0.0


def parse_fault(spec: str, joint_ranges: torch.Tensor) -> list[JointFault]:
    """`FR_calf:locked`, `FR_calf:locked:-1.2`, `FR_calf:locked:hold`, `RR_thigh:weakened:0.0`, `none`."""
    if spec.strip().lower() == "none":
        return []
    parts = spec.split(":")
    if len(parts) not in (2, 3):
        raise ConfigError(f"fault {spec!r} must be JOINT:KIND[:VALUE] or none, e.g. FR_calf:locked:hold")
    joint, kind = joint_index(parts[0]), parts[1]
    if kind not in FAULT_KINDS:
        raise ConfigError(f"unknown fault kind {kind!r}; allowed: {', '.join(FAULT_KINDS)}")
    if len(parts) == 2:
        return [JointFault(joint, kind, None if kind == "locked" else 0.0)]
    text = parts[2]
    if kind == "locked" and text == "hold":
        return [JointFault(joint, kind, "hold")]
    try:
        value = float(text)
    except ValueError:
        allowed = "a q_cen in rad or 'hold'" if kind == "locked" else "a k_tau in [0, 1]"
        raise ConfigError(f"fault value {text!r} of {parts[0]}:{kind} must be {allowed}") from None
    if kind == "locked":
        lo, hi = joint_ranges[joint].tolist()
        if not lo <= value <= hi:
            raise ConfigError(f"q_cen {value} of {parts[0]} is outside its joint range [{lo:.4g}, {hi:.4g}] rad")
    elif not 0.0 <= value <= 1.0:
        raise ConfigError(f"k_tau {value} of {parts[0]} is outside [0, 1]")
    return [JointFault(joint, kind, value)]


def parse_scenario(specs: list[str], onset: float, joint_ranges: torch.Tensor) -> FaultScenario:
    faults = [f for spec in specs for f in parse_fault(spec, joint_ranges)]
    if len({f.joint for f in faults}) != len(faults):
        raise ConfigError("a joint can carry one fault at a time; got " + ", ".join(specs))
    if onset < 0:
        raise ConfigError(f"fault onset must be >= 0 s, got {onset}")
    return FaultScenario(faults, onset)


FALL_DECAY = 0.95  # per curriculum update: the fall rates remember the last ~20 iterations


class FailureCurriculum:
    """The sampling ranges of q_cen (per joint) and k_tau, widened as the policy succeeds, and the
    weights of the faulty-joint draw per (kind, joint), from the falls of finished episodes."""

    def __init__(self, cfg: FaultCfg, default_pos: torch.Tensor, joint_ranges: torch.Tensor):
        self.cfg = cfg
        self.q_min, self.q_max = joint_ranges[:, 0].clone(), joint_ranges[:, 1].clone()
        start = cfg.k_max if cfg.curriculum else 0.0
        self.q_low = default_pos.clone() if cfg.curriculum else self.q_min.clone()
        self.q_high = default_pos.clone() if cfg.curriculum else self.q_max.clone()
        self.k_low = torch.tensor(start)
        self.level = torch.tensor(0)  # widenings so far: one test of all faulty episodes widens both ranges (paper)
        self.joint_weights = torch.tensor(cfg.joint_weights)  # of each joint in the faulty-joint draw
        # decayed counts of finished episodes with each (locked, weakened) x joint fault, of their
        # falls, and the sum of their scores
        self.episodes, self.falls, self.scores = torch.zeros(2, 12), torch.zeros(2, 12), torch.zeros(2, 12)
        # decayed sum and count of the scores of the faulty episodes drawn at the present level
        self.score_sum, self.score_count = torch.tensor(0.0), torch.tensor(0.0)

    def record(self, kind: torch.Tensor, fell: torch.Tensor, score: torch.Tensor, drawn_level: torch.Tensor) -> None:
        """Count finished episodes: (n, 12) fault kinds they ran with, (n,) whether they fell, their
        task reward as a share of the most a full episode earns, and the (n,) level of the ranges
        their faults were drawn at (-1: of none). Only the episodes of the present ranges judge
        them: episodes drawn before the last widening would let the ranges run ahead of what the
        policy has been tried on."""
        faulty = torch.stack([kind == LOCKED, kind == WEAKENED]).float()  # (2, n, 12), on the env's device
        self.episodes += faulty.sum(1).cpu()  # only the (2, 12) sums leave the device
        falls, scores = torch.einsum("knj,nc->ckj", faulty, torch.stack([fell.float(), score.float()], 1)).cpu()
        self.falls += falls
        self.scores += scores
        judged = ((kind != HEALTHY).any(1) & (drawn_level == self.level.to(drawn_level.device))).float()
        self.score_sum += (score * judged).sum().cpu()  # a mask, not an index: no extra device sync
        self.score_count += judged.sum().cpu()

    def success(self) -> torch.Tensor:
        """The faulty episodes' mean score at the present level (0 before one has finished)."""
        return torch.where(self.score_count > 0, self.score_sum / self.score_count.clamp(min=1e-12), 0.0)

    def fall_rates(self) -> torch.Tensor:
        """(2, 12) fall rate per (kind, joint), with one fall in two episodes as the prior."""
        return (self.falls + 1.0) / (self.episodes + 2.0)

    def shortfalls(self) -> torch.Tensor:
        """(2, 12) 1 - mean score per (kind, joint), with a score of 0.5 in two episodes as the prior."""
        return (self.episodes - self.scores + 1.0) / (self.episodes + 2.0)

    def update(self) -> bool:
        """Age the counts; widen the ranges once if the faulty episodes of the present level passed the threshold."""
        for count in (self.episodes, self.falls, self.scores, self.score_sum, self.score_count):
            count.mul_(FALL_DECAY)
        passed = bool(self.score_count > 0) and bool(self.success() > self.cfg.reward_threshold)
        if not self.cfg.curriculum or not passed:
            return False
        self.q_low = torch.maximum(self.q_low - self.cfg.delta_q, self.q_min)
        self.q_high = torch.minimum(self.q_high + self.cfg.delta_q, self.q_max)
        self.k_low = torch.clamp(self.k_low - self.cfg.delta_k, min=0.0)
        self.level += 1
        self.score_sum.zero_()
        self.score_count.zero_()
        return True

    def state_dict(self) -> dict:
        return {"q_low": self.q_low, "q_high": self.q_high, "k_low": self.k_low, "level": self.level,
                "episodes": self.episodes, "falls": self.falls, "scores": self.scores, "score_sum": self.score_sum,
                "score_count": self.score_count}

    def load_state_dict(self, state: dict) -> None:
        self.q_low, self.q_high = state["q_low"].clone(), state["q_high"].clone()
        self.k_low = state["k_low"].clone()
        # checkpoints of the retired per-kind pacing: a level per range, the q_cen one first
        self.level = torch.as_tensor(state["level"]).reshape(-1)[0].clone()
        if "falls" in state:  # checkpoints from before the weighted draw start it from the prior
            self.episodes, self.falls = state["episodes"].clone(), state["falls"].clone()
            # from before the shortfall: its episodes at the prior's score
            self.scores = state["scores"].clone() if "scores" in state else 0.5 * self.episodes
        # checkpoints from before the faulty-episode score, or of per-kind pacing, start it empty
        if "score_sum" in state and state["score_sum"].numel() == 1:
            self.score_sum = state["score_sum"].reshape(()).clone()
            self.score_count = state["score_count"].reshape(()).clone()


class JointFaults:
    """Per-env fault state: which joints fail, how, from when; applied to the simulator."""

    def __init__(self, cfg: FaultCfg, sim, default_pos: torch.Tensor, joint_ranges: torch.Tensor,
                 generator: torch.Generator):
        n, dev = sim.num_envs, default_pos.device
        self.cfg, self.sim, self._gen = cfg, sim, generator
        self.default_pos = default_pos
        self.curriculum = FailureCurriculum(cfg, default_pos.cpu(), joint_ranges.cpu())
        # forced scenarios (evaluation): env i gets scenarios[forced[i]] at its resets; -1 draws as in training
        self.scenarios: list[FaultScenario] = []
        self.forced = torch.full((n,), -1, dtype=torch.long, device=dev)
        self.kind = torch.zeros(n, 12, dtype=torch.long, device=dev)
        self.q_cen = default_pos.expand(n, 12).clone()
        self.k_tau = torch.ones(n, 12, device=dev)
        self.hold = torch.zeros(n, 12, dtype=torch.bool, device=dev)
        self.onset = torch.zeros(n, device=dev)
        self.active = torch.zeros(n, dtype=torch.bool, device=dev)
        self.drawn_level = torch.zeros(n, dtype=torch.long, device=dev)  # the curriculum level of each draw

    @property
    def faulty(self) -> torch.Tensor:
        """(N,) bool: the env's episode has a fault drawn, set in or still to come."""
        return (self.kind != HEALTHY).any(1)

    @property
    def vector(self) -> torch.Tensor:
        """The true fault vector f_t (N, 12): 1 on a failed joint once its fault has set in."""
        return ((self.kind != HEALTHY) & self.active[:, None]).float()

    def force(self, scenario: FaultScenario | None, env_ids: torch.Tensor | None = None) -> None:
        """Give envs (default: all) this scenario at their resets (None: sample as in training)."""
        if env_ids is None:
            self.scenarios = []
            env_ids = torch.arange(len(self.forced), device=self.forced.device)
        if scenario is not None:
            self.scenarios.append(scenario)
        self.forced[env_ids] = len(self.scenarios) - 1 if scenario is not None else -1

    def sample(self, env_ids: torch.Tensor) -> None:
        """Draw the faults of envs that are being reset; they are healthy until update() sees their onset."""
        if len(env_ids) == 0:
            return
        forced = self.forced[env_ids]
        if not (forced >= 0).any():  # training: one draw for all
            self._start(env_ids, None)
            return
        for index in forced.unique().tolist():
            self._start(env_ids[forced == index], self.scenarios[index] if index >= 0 else None)

    def _start(self, env_ids: torch.Tensor, scenario: FaultScenario | None) -> None:
        """New episodes' faults: `scenario`'s, or drawn from the curriculum's ranges (None)."""
        n, dev = len(env_ids), self.kind.device
        kind, q_cen, k_tau, hold = self._scenario_state(scenario or FaultScenario(), n)
        drawn = self.curriculum.level.to(dev).expand(n).clone()  # the level of the ranges they are drawn at
        if scenario is not None:
            onset = torch.full((n,), scenario.onset, device=dev)
        else:
            cfg, cur = self.cfg, self.curriculum
            u = lambda *shape: torch.rand(*shape, device=dev, generator=self._gen)  # noqa: E731
            faulty = u(n) < cfg.fault_probability
            count = 1 + (u(n) * cfg.max_faulty_joints).long().clamp(max=cfg.max_faulty_joints - 1)
            race = -torch.log1p(-u(n, 12))  # Exp(1) per joint
            locked = u(n, 12) < cfg.locked_probability
            weights = (cur.joint_weights / cur.joint_weights.sum()).to(dev)
            # exponential race: the joints with the smallest Exp(1) / weight fail, which draws them
            # without replacement in proportion to their weights (uniform weights: a random permutation)
            rank = (race / weights).argsort(dim=1).argsort(dim=1)
            chosen = faulty[:, None] & (rank < count[:, None])
            kind[chosen & locked] = LOCKED
            kind[chosen & ~locked] = WEAKENED
            q_low, q_high = cur.q_low.to(dev), cur.q_high.to(dev)
            q_cen = torch.where(kind == LOCKED, q_low + (q_high - q_low) * u(n, 12), q_cen)
            k_low = cur.k_low.to(dev).expand(n, 1)
            if cfg.full_k_range_share > 0:  # drawn only when asked, so the default keeps its random stream
                full = u(n) < cfg.full_k_range_share
                k_low = torch.where(full[:, None], 0.0, k_low)
                drawn[full & (kind == WEAKENED).any(1)] = -1  # of no level: they never judge the ranges
            k_tau = torch.where(kind == WEAKENED, k_low + (cfg.k_max - k_low) * u(n, 12), k_tau)
            onset = cfg.onset[0] + (cfg.onset[1] - cfg.onset[0]) * u(n)
        self.kind[env_ids], self.q_cen[env_ids], self.k_tau[env_ids] = kind, q_cen, k_tau
        self.hold[env_ids], self.onset[env_ids] = hold, onset
        self.drawn_level[env_ids] = drawn
        self.active[env_ids] = False
        later = env_ids[onset > 0]  # healthy until their onset; the rest set in at update(), now
        if len(later):
            self._apply(later)

    def _scenario_state(self, scenario: FaultScenario, n: int) -> tuple[torch.Tensor, ...]:
        """(kind, q_cen, k_tau, hold) of n envs given `scenario` (healthy where it names no joint)."""
        dev = self.kind.device
        kind = torch.zeros(n, 12, dtype=torch.long, device=dev)
        q_cen = self.default_pos.expand(n, 12).clone()
        k_tau = torch.ones(n, 12, device=dev)
        hold = torch.zeros(n, 12, dtype=torch.bool, device=dev)
        for f in scenario.faults:
            kind[:, f.joint] = LOCKED if f.kind == "locked" else WEAKENED
            if f.kind == "locked":
                hold[:, f.joint] = f.value == "hold"
                if isinstance(f.value, float):
                    q_cen[:, f.joint] = f.value
            else:
                k_tau[:, f.joint] = float(f.value)
        return kind, q_cen, k_tau, hold

    def inject(self, env_ids: torch.Tensor, scenario: FaultScenario, joint_pos: torch.Tensor) -> None:
        """Replace the faults of running envs by `scenario` now, mid-episode: f_t flips at once and a
        `hold` lock takes the joint's angle of this moment (a healthy scenario repairs the joints)."""
        kind, q_cen, k_tau, hold = self._scenario_state(scenario, len(env_ids))
        self.kind[env_ids], self.k_tau[env_ids] = kind, k_tau
        self.q_cen[env_ids] = torch.where(hold, joint_pos[env_ids], q_cen)
        self.hold[env_ids] = False  # already resolved to this moment's angle
        self.onset[env_ids] = 0.0
        self.active[env_ids] = True
        self._apply(env_ids)

    def update(self, episode_time: torch.Tensor, joint_pos: torch.Tensor) -> None:
        """Set in the faults whose onset time has come (a `hold` lock takes the angle of now)."""
        starting = (~self.active & (episode_time >= self.onset)).nonzero().flatten()
        if len(starting) == 0:
            return
        held = self.hold[starting]
        self.q_cen[starting] = torch.where(held, joint_pos[starting], self.q_cen[starting])
        self.active[starting] = True
        self._apply(starting)

    def _apply(self, env_ids: torch.Tensor) -> None:
        active = self.active[env_ids, None]
        locked = (self.kind[env_ids] == LOCKED) & active
        weakened = (self.kind[env_ids] == WEAKENED) & active
        inf = torch.full_like(self.q_cen[env_ids], float("inf"))
        thr = self.cfg.lock_threshold
        low = torch.where(locked, self.q_cen[env_ids] - thr, -inf)
        high = torch.where(locked, self.q_cen[env_ids] + thr, inf)
        scale = torch.where(weakened, self.k_tau[env_ids], torch.ones_like(inf))
        self.sim.set_target_bounds(env_ids, low, high)
        self.sim.set_torque_scale(env_ids, scale)
