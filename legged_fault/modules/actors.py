"""Policies as rsl-rl models (built as `cls(obs, obs_groups, obs_set, output_dim, **cfg)`).

- `EstimatorActor`: pi(o_t, estimator features) with an estimator from femnet.py inside; the
  estimator is trained by its own loss only (EstimatorPPO) and its estimates reach the policy
  detached, while its `policy_parameters()` (FEMNet's FiLM) learn from PPO with the policy.
- `HistoryEncoderActor`: pi(o_t, encoder(history)), the encoder trained end to end (the student
  of the `kim` variant: an implicit joint-state estimator distilled from a privileged teacher).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from typing import Generic, TypeVar

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from legged_fault.modules.femnet import Estimate

# estimates whose true values (observation groups of the same name) may stand in: evaluation with the
# true v_t or f_t, to tell the estimator's error from the policy's
TRUE_INPUTS = {"lin_vel": "base_lin_vel", "fault": "fault"}

T = TypeVar("T")


class _HeldByBatch(Generic[T]):
    """A value computed once per batch object while `holding()`: an update's epochs revisit the
    same minibatch objects (runners/storage.py). Outside, `get` computes anew."""

    def __init__(self) -> None:
        self._held: dict[int, tuple[TensorDict, T]] | None = None

    @contextmanager
    def holding(self) -> Iterator[None]:
        self._held = {}
        try:
            yield
        finally:
            self._held = None

    def get(self, obs: TensorDict, compute: Callable[[], T]) -> T:
        if self._held is None:
            return compute()
        held = self._held.get(id(obs))
        if held is None or held[0] is not obs:
            held = self._held[id(obs)] = (obs, compute())  # the batch held too, so that no other takes its id
        return held[1]


class _HistoryMixin:
    obs_normalizer: torch.nn.Module
    obs_dim: int
    history_group: str
    _histories: _HeldByBatch[torch.Tensor]

    def _init_history(self, history_group: str) -> None:
        self.history_group = history_group
        self._histories = _HeldByBatch()

    def normalized_history(self, obs: TensorDict) -> torch.Tensor:
        """The history with each frame normalised by the policy's own o_t normaliser."""
        def normalize() -> torch.Tensor:
            history = obs[self.history_group]
            frames = history.view(history.shape[0], -1, self.obs_dim)
            return self.obs_normalizer(frames).reshape(history.shape)

        return self._histories.get(obs, normalize)

    def holding_histories(self) -> AbstractContextManager[None]:
        """Within, each batch's normalised history is computed once and reused, while the
        normaliser stands still: for the ftnet variant's 50 frames, normalising anew in every
        estimator step took a tenth of an update."""
        return self._histories.holding()


class EstimatorActor(_HistoryMixin, MLPModel):
    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 estimator: dict, history_group: str = "history", **mlp_cfg) -> None:
        est_class, est_cfg = resolve_class(estimator)
        est = est_class(obs[history_group].shape[-1], **est_cfg)
        self._feature_dim = est.feature_dim  # needed by MLPModel.__init__, before submodules may be set
        super().__init__(obs, obs_groups, obs_set, output_dim, **mlp_cfg)
        self.estimator = est
        self._init_history(history_group)
        self.true_inputs: frozenset[str] = frozenset()  # keys of TRUE_INPUTS fed true, not estimated
        self.last_estimate: Estimate | None = None
        self._estimates: _HeldByBatch[Estimate] = _HeldByBatch()  # see holding_estimates

    def _get_latent_dim(self) -> int:
        return self.obs_dim + self._feature_dim

    @property
    def estimated_inputs(self) -> tuple[str, ...]:
        """The keys of TRUE_INPUTS this actor's estimator gives the policy."""
        return ("lin_vel", "fault") if self.estimator.estimate_fault else ("lin_vel",)

    def estimator_parameters(self) -> list[torch.nn.Parameter]:
        """The estimator's parameters that learn from its own loss (all but its policy_parameters)."""
        policy = set(self.estimator.policy_parameters())
        return [p for p in self.estimator.parameters() if p not in policy]

    def estimate(self, obs: TensorDict) -> Estimate:
        return self.estimator(self.normalized_history(obs))

    def holding_estimates(self) -> AbstractContextManager[None]:
        """Within, a batch's estimates for the policy are computed once and reused, while the
        estimator and the normaliser stand still (PPO's epochs): for the ftnet variant's 50
        frames the recomputing took a fifth of an update."""
        return self._estimates.holding()

    def _policy_estimate(self, obs: TensorDict) -> Estimate:
        def estimate() -> Estimate:
            with torch.no_grad():  # the PPO loss stops at the estimates: the encoder learns from L_FEM alone
                return self.estimate(obs)

        return self._estimates.get(obs, estimate)

    def fed_truth(self, obs: TensorDict) -> dict[str, torch.Tensor]:
        """The true values that stand in for estimates (`true_inputs`), by TRUE_INPUTS key."""
        return {key: obs[group] for key, group in TRUE_INPUTS.items() if key in self.true_inputs}

    def get_latent(self, obs: TensorDict, masks=None, hidden_state=None) -> torch.Tensor:
        o = super().get_latent(obs, masks, hidden_state)
        self.last_estimate = est = self._policy_estimate(obs)
        # FiLM (FEMNet's policy_parameters) runs outside no_grad: it learns from the PPO loss
        return torch.cat([o, self.estimator.features(est, **self.fed_truth(obs))], dim=-1)


class HistoryEncoderActor(_HistoryMixin, MLPModel):
    def __init__(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int,
                 latent_dim: int = 16, encoder_dims: tuple[int, ...] = (128, 64), history_group: str = "history",
                 **mlp_cfg) -> None:
        self._latent = latent_dim
        super().__init__(obs, obs_groups, obs_set, output_dim, **mlp_cfg)
        self._init_history(history_group)
        self.encoder = MLP(obs[history_group].shape[-1], latent_dim, encoder_dims, mlp_cfg.get("activation", "elu"))

    def _get_latent_dim(self) -> int:
        return self.obs_dim + self._latent

    def get_latent(self, obs: TensorDict, masks=None, hidden_state=None) -> torch.Tensor:
        o = super().get_latent(obs, masks, hidden_state)
        return torch.cat([o, self.encoder(self.normalized_history(obs))], dim=-1)
