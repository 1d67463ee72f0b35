"""Estimators that read the observation history: FEMNet (paper II-C), CENet and an FT-Net-style adaptor.

Each estimator maps the normalised history (n, H * 45) to an `Estimate` and offers
- `features(estimate)`: what the policy is fed (always from the latent MEAN, never a sample,
  so that rsl-rl's recomputed action log-probability matches the rollout's);
- `losses(estimate, batch)`: its supervised / VAE losses, trained by its own optimizer;
- `policy_parameters()`: the parameters that belong to the policy instead (FEMNet's FiLM), which
  PPO's optimizer steps; every other parameter learns from `losses` alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F
from rsl_rl.modules import MLP

NUM_JOINTS = 12
OBS_DIM = 45


@dataclass
class Estimate:
    lin_vel: torch.Tensor  # (n, 3) body-frame velocity, m/s
    fault_logits: torch.Tensor | None = None  # (n, 12)
    z_mean: torch.Tensor | None = None  # (n, latent)
    z_logvar: torch.Tensor | None = None

    @property
    def fault_prob(self) -> torch.Tensor | None:
        return None if self.fault_logits is None else torch.sigmoid(self.fault_logits)


@dataclass
class Targets:
    lin_vel: torch.Tensor  # true v_t
    fault: torch.Tensor  # true f_t
    next_obs: torch.Tensor  # normalised o_{t+1} of the same env (the terminal observation where it reset)


class FEMNet(nn.Module):
    """Encoder over the history -> v_t, fault logits f_t, latent z_t ~ N(mean, exp(logvar));
    decoder z_t -> o_{t+1}; FiLM modulation z~_t = gamma_1(f_t) * z_t + gamma_2(f_t).

    With estimate_fault=False it is DreamWaQ's CENet (no f_t, no modulation); with
    modulate=False f_t goes to the policy beside an unmodulated z_t.

    The paper says FiLM "learns modulation parameters" without naming the loss. Here it learns
    from PPO's loss, as a conditioning layer inside the policy: the surrogate's gradients reach the
    FiLM MLP and stop at z_t and f_t (the encoder and its heads learn from L_FEM alone). Its last
    layer starts at zero, so z~_t = z_t at iteration 0.
    """

    def __init__(self, history_dim: int, obs_dim: int = OBS_DIM, latent_dim: int = 16,
                 encoder_dims: tuple[int, ...] = (128, 64), decoder_dims: tuple[int, ...] = (64, 128),
                 modulation_dims: tuple[int, ...] = (64,), estimate_fault: bool = True, modulate: bool = True,
                 kl_weight: float = 0.1, activation: str = "elu") -> None:
        super().__init__()
        if modulate and not estimate_fault:
            raise ValueError("modulation needs the fault estimate (estimate_fault=True)")
        self.latent_dim, self.estimate_fault = latent_dim, estimate_fault
        self.modulate, self.kl_weight = modulate, kl_weight
        self.encoder = MLP(history_dim, encoder_dims[-1], encoder_dims[:-1], activation, last_activation=activation)
        width = encoder_dims[-1]
        self.lin_vel_head = nn.Linear(width, 3)
        self.fault_head = nn.Linear(width, NUM_JOINTS) if estimate_fault else None
        self.z_head = nn.Linear(width, 2 * latent_dim)
        self.decoder = MLP(latent_dim, obs_dim, decoder_dims, activation)
        self.film = MLP(NUM_JOINTS, 2 * latent_dim, modulation_dims, activation) if modulate else None
        if self.film is not None:  # gamma_1 = 1 + film[:latent], gamma_2 = film[latent:]: the identity at start
            nn.init.zeros_(self.film[-1].weight)
            nn.init.zeros_(self.film[-1].bias)

    @property
    def feature_dim(self) -> int:
        return 3 + (NUM_JOINTS if self.estimate_fault else 0) + self.latent_dim

    def forward(self, history: torch.Tensor) -> Estimate:
        h = self.encoder(history)
        z_mean, z_logvar = self.z_head(h).chunk(2, dim=-1)
        logits = self.fault_head(h) if self.fault_head is not None else None
        return Estimate(self.lin_vel_head(h), logits, z_mean, z_logvar)

    def policy_parameters(self) -> list[nn.Parameter]:
        return [] if self.film is None else list(self.film.parameters())

    def modulation(self, fault_prob: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(gamma_1, gamma_2) of f_t."""
        gamma = self.film(fault_prob)
        return 1.0 + gamma[..., : self.latent_dim], gamma[..., self.latent_dim :]

    def modulated(self, z: torch.Tensor, fault_prob: torch.Tensor) -> torch.Tensor:
        gamma_1, gamma_2 = self.modulation(fault_prob)
        return gamma_1 * z + gamma_2

    def features(self, est: Estimate, lin_vel: torch.Tensor | None = None,
                 fault: torch.Tensor | None = None) -> torch.Tensor:
        """[v, f, z~] for the policy; true v/f may stand in for the estimates (evaluation)."""
        v = est.lin_vel if lin_vel is None else lin_vel
        if not self.estimate_fault:
            return torch.cat([v, est.z_mean], dim=-1)
        f = est.fault_prob if fault is None else fault
        z = self.modulated(est.z_mean, f) if self.modulate else est.z_mean
        return torch.cat([v, f, z], dim=-1)

    def losses(self, est: Estimate, targets: Targets) -> dict[str, torch.Tensor]:
        z = est.z_mean + torch.randn_like(est.z_mean) * torch.exp(0.5 * est.z_logvar)  # reparameterised sample
        kl = -0.5 * (1 + est.z_logvar - est.z_mean.square() - est.z_logvar.exp()).sum(-1).mean()
        losses = {
            "lin_vel_mse": F.mse_loss(est.lin_vel, targets.lin_vel),
            "recon": F.mse_loss(self.decoder(z), targets.next_obs),
            "kl": kl,
        }
        if est.fault_logits is not None:
            # on logits: numerically stable, and the paper's choice over MSE for a binary target
            losses["fault_bce"] = F.binary_cross_entropy_with_logits(est.fault_logits, targets.fault)
        return losses

    def total(self, losses: dict[str, torch.Tensor]) -> torch.Tensor:
        """L_FEM = BCE + MSE + (reconstruction + beta KL)."""
        return sum(v * (self.kl_weight if k == "kl" else 1.0) for k, v in losses.items())


class FTNetAdaptor(nn.Module):
    """After FT-Net: a 1D-CNN adaptor over the last 50 observations that estimates v_t and f_t
    explicitly (regression and BCE), fed to the policy beside o_t. No latent, no decoder."""

    def __init__(self, history_dim: int, obs_dim: int = OBS_DIM, channels: int = 32, activation: str = "elu") -> None:
        super().__init__()
        self.obs_dim, self.frames = obs_dim, history_dim // obs_dim
        act = nn.ELU if activation == "elu" else nn.ReLU
        # temporal convolutions as in RMA-style adaptation modules: 50 -> 11 -> 7 -> 3 frames; the
        # first window starts at o_t, so the 2 frames a stride of 4 leaves out are the oldest
        self.conv = nn.Sequential(
            nn.Conv1d(obs_dim, channels, kernel_size=8, stride=4), act(),
            nn.Conv1d(channels, channels, kernel_size=5), act(),
            nn.Conv1d(channels, channels, kernel_size=5), act(),
            nn.Flatten(),
        )
        with torch.no_grad():
            width = self.conv(torch.zeros(1, obs_dim, self.frames)).shape[-1]
        self.head = nn.Linear(width, 3 + NUM_JOINTS)
        self.estimate_fault = True

    @property
    def feature_dim(self) -> int:
        return 3 + NUM_JOINTS

    def policy_parameters(self) -> list[nn.Parameter]:
        return []

    def forward(self, history: torch.Tensor) -> Estimate:
        # history is newest first, so time runs back from o_t. The first convolution reads the
        # stored (n, time, channels) layout as a channels-last image (n, channels, 1, time): the
        # same Conv1d weights, while Conv1d's (n, channels, time) would first copy the 50 frames
        # into its own layout (2-2.5x the adaptor's forward and backward on a CPU)
        first = self.conv[0]
        image = history.view(-1, 1, self.frames, self.obs_dim).permute(0, 3, 1, 2)
        y = F.conv2d(image, first.weight.unsqueeze(2), first.bias, stride=(1, first.stride[0])).squeeze(2)
        out = self.head(self.conv[1:](y))
        return Estimate(out[..., :3], out[..., 3:])

    def features(self, est: Estimate, lin_vel: torch.Tensor | None = None,
                 fault: torch.Tensor | None = None) -> torch.Tensor:
        v = est.lin_vel if lin_vel is None else lin_vel
        f = est.fault_prob if fault is None else fault
        return torch.cat([v, f], dim=-1)

    def losses(self, est: Estimate, targets: Targets) -> dict[str, torch.Tensor]:
        return {
            "lin_vel_mse": F.mse_loss(est.lin_vel, targets.lin_vel),
            "fault_bce": F.binary_cross_entropy_with_logits(est.fault_logits, targets.fault),
        }

    def total(self, losses: dict[str, torch.Tensor]) -> torch.Tensor:
        return sum(losses.values())
