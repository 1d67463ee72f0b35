"""PPO with the estimator loss L_FEM (paper eq. 5), on rsl-rl-lib 5.5.1's PPO.

PPO's own update runs first, on features the rollout also saw (so its ratio starts at 1 on the
first minibatch); it steps the policy with FEMNet's FiLM, whose gradients stop at the estimates
z_t and f_t. Then the estimator's encoder and heads train on the same stored batch, with its own optimizer,
for the same epochs and minibatches (with their mirror images where PPO's have them, see
runners/mirror.py). The reconstruction target o_{t+1} is stored beside o_t as the group
`next_policy`: the env's `terminal_obs`, which is the observation that followed o_t in the same
env (the terminal one where the env reset). With a kickstart teacher (runners/kickstart.py) the
policy head takes one more step per minibatch, towards the teacher's actions on the samples it
teaches.
"""

from __future__ import annotations

from itertools import chain

import torch
import torch.nn as nn
from rsl_rl.algorithms import PPO
from rsl_rl.utils import reduce_gradients_in_buckets, resolve_optimizer
from tensordict import TensorDict

from legged_fault.metrics import fault_metrics
from legged_fault.modules.actors import EstimatorActor
from legged_fault.modules.femnet import Targets
from legged_fault.runners.kickstart import Kickstart, KickstartCfg, load_teacher
from legged_fault.runners.mirror import NEXT_OBS, MirrorPPO


class EstimatorPPO(MirrorPPO):
    actor: EstimatorActor

    def __init__(self, actor: EstimatorActor, critic, storage, estimator_learning_rate: float = 1e-3,
                 kickstart: dict | None = None, **ppo_cfg) -> None:
        super().__init__(actor, critic, storage, **ppo_cfg)
        optimizer = resolve_optimizer(ppo_cfg.get("optimizer", "adam"))
        self.estimator_params = self._raw_actor.estimator_parameters()
        estimator = set(self.estimator_params)
        # PPO's optimizer steps the policy, FiLM included, and not the estimator: it learns from L_FEM alone
        policy_params = [p for p in self._raw_actor.parameters() if p not in estimator]
        self.optimizer = optimizer(chain(policy_params, self.critic.parameters()), lr=self.learning_rate)
        self.estimator_optimizer = optimizer(self.estimator_params, lr=estimator_learning_rate)
        self.iteration = 0
        storage.observations[NEXT_OBS] = torch.zeros_like(storage.observations["policy"])
        self.kickstart_cfg = KickstartCfg(**kickstart) if kickstart else None
        self.kickstart: Kickstart | None = None  # set by construct_algorithm, which has the env
        if self.kickstart_cfg:
            # the head alone: the estimator learns from L_FEM, and the action std from PPO
            self.kickstart_optimizer = optimizer(self._raw_actor.mlp.parameters(), lr=self.learning_rate)

    @staticmethod
    def construct_algorithm(obs: TensorDict, env, cfg: dict, device: str) -> EstimatorPPO:
        alg = PPO.construct_algorithm(obs, env, cfg, device)
        if alg.kickstart_cfg:
            mirror = env.mirror if alg.kickstart_cfg.mirror else None
            alg.kickstart = Kickstart(alg.kickstart_cfg, load_teacher(alg.kickstart_cfg, obs, device), mirror, device)
        return alg

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        est = self._raw_actor.last_estimate  # from act() on the observation of this transition
        observed = self.transition.observations
        observed[NEXT_OBS] = extras["terminal_obs"].to(self.device)
        log = extras.setdefault("log", {})
        log["Estimator/lin_vel_error"] = (est.lin_vel - observed["base_lin_vel"]).norm(dim=-1).mean()
        if est.fault_logits is not None:
            for key, value in fault_metrics(est.fault_prob, observed["fault"]).items():
                log[f"Estimator/{key}"] = value
        if getattr(self._raw_actor.estimator, "film", None) is not None:  # how far FiLM is from the identity
            fault = self._raw_actor.fed_truth(observed).get("fault", est.fault_prob)
            gamma_1, gamma_2 = self._raw_actor.estimator.modulation(fault)
            log["Modulation/gamma1_abs"], log["Modulation/gamma2_abs"] = gamma_1.abs().mean(), gamma_2.abs().mean()
        super().process_env_step(obs, rewards, dones, extras)

    def update(self) -> dict[str, float]:
        with self._raw_actor.holding_histories():  # the normaliser stands still for the whole update
            return self._update()

    def _update(self) -> dict[str, float]:
        with self._raw_actor.holding_estimates():  # the estimator stands still while PPO steps
            losses = super().update()  # leaves the stored batch in place (it only rewinds the cursor)
        sums: dict[str, float] = {}
        count = taught = 0
        actor, estimator = self._raw_actor, self._raw_actor.estimator
        kick_weight = 0.0
        if self.kickstart:
            kick_weight, sums["kickstart"] = self.kickstart.weight(self.iteration), 0.0
        for batch in self.storage.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs):
            obs = batch.observations
            if kick_weight > 0:  # 0 without a teacher, or once annealed out: then the teacher rests
                loss, n = self._kickstart_step(obs, kick_weight)
                sums["kickstart"] += loss
                taught += n
            if self.symmetry:  # the estimator learns from the mirrored histories too
                obs = batch.augmented_observations
            with torch.autocast(torch.device(self.device).type, torch.bfloat16, enabled=self.use_mixed_precision):
                est = actor.estimate(obs)
                targets = Targets(obs["base_lin_vel"], obs["fault"], actor.obs_normalizer(obs[NEXT_OBS]))
                parts = estimator.losses(est, targets)
            self.estimator_optimizer.zero_grad()
            estimator.total(parts).backward()
            if self.is_multi_gpu:
                reduce_gradients_in_buckets(self.estimator_params, self.gpu_world_size, self.grad_reduce_bucket_mb)
            nn.utils.clip_grad_norm_(self.estimator_params, self.max_grad_norm)
            self.estimator_optimizer.step()
            for key, value in parts.items():
                sums[key] = sums.get(key, 0.0) + value.item()
            count += 1
        self.estimator_optimizer.zero_grad()  # no stale gradients for PPO's reduction to carry
        self.iteration += 1
        losses |= {key: value / count for key, value in sums.items()}
        if self.kickstart:
            self.kickstart_optimizer.zero_grad()
            samples = self.num_learning_epochs * self.storage.num_envs * self.storage.num_transitions_per_env
            losses["kickstart_share"] = taught / samples  # of the stored samples, those it taught
            losses["kickstart_weight"] = kick_weight
        return losses

    def _kickstart_step(self, obs: TensorDict, weight: float = 1.0) -> tuple[float, int]:
        """One step of the policy head towards the teacher's action means, at PPO's learning rate x
        weight; (loss, samples taught)."""
        params = list(self._raw_actor.mlp.parameters())
        with torch.autocast(torch.device(self.device).type, torch.bfloat16, enabled=self.use_mixed_precision):
            loss, taught = self.kickstart.loss(self._raw_actor, obs)
        self.kickstart_optimizer.zero_grad()
        if loss is not None:
            loss.backward()
        if self.is_multi_gpu:  # every rank reduces (and steps), taught samples or none
            for p in params:
                if p.grad is None:
                    p.grad = torch.zeros_like(p)
            reduce_gradients_in_buckets(params, self.gpu_world_size, self.grad_reduce_bucket_mb)
        elif loss is None:
            return 0.0, 0
        nn.utils.clip_grad_norm_(params, self.max_grad_norm)
        for group in self.kickstart_optimizer.param_groups:
            group["lr"] = self.learning_rate * weight  # PPO's adaptive rate, scaled
        self.kickstart_optimizer.step()
        return (0.0 if loss is None else loss.item()), taught

    def save(self) -> dict:
        saved = super().save() | {"estimator_optimizer_state_dict": self.estimator_optimizer.state_dict(),
                                  "estimator_iteration": self.iteration}
        if self.kickstart_cfg:
            saved["kickstart_optimizer_state_dict"] = self.kickstart_optimizer.state_dict()
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        if load_cfg is None or load_cfg.get("optimizer"):
            self.estimator_optimizer.load_state_dict(loaded_dict["estimator_optimizer_state_dict"])
            # a run kickstarted from a resume starts its optimizer afresh
            if self.kickstart_cfg and "kickstart_optimizer_state_dict" in loaded_dict:
                self.kickstart_optimizer.load_state_dict(loaded_dict["kickstart_optimizer_state_dict"])
        self.iteration = loaded_dict.get("estimator_iteration", 0)
        return load_iteration
