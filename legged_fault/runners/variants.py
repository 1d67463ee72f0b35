"""The variants, in one place: each is an rsl-rl train config over the same env, curricula and faults.

| variant | policy input | estimator (its loss) |
|---|---|---|
| `dreamflex` | o_t, v_t, f_t, z~_t (FiLM on z_t) | FEMNet over the history (BCE on f + MSE on v + VAE); FiLM: below |
| `no_fault_vector` | o_t, v_t, z_t | CENet as in DreamWaQ (MSE on v + VAE) |
| `no_modulation` | o_t, v_t, f_t, z_t | FEMNet without FiLM (BCE + MSE + VAE) |
| `oracle` | o_t and the privileged state (true v_t, f_t, d_t, height scan) | none |
| `ftnet` | o_t, v_t, f_t | after FT-Net: 1D-CNN adaptor over 50 observations (MSE + BCE) |
| `kim` | teacher: as `oracle`; student: o_t, encoder(history) | after Kim et al.: distillation (below) |

In `dreamflex`, z~_t = gamma_1(f_t) z_t + gamma_2(f_t): FiLM (gamma_1, gamma_2) learns from the PPO loss
with the policy, its gradients stopped at z_t and f_t (the paper names no loss for it). In `kim`, the
student's history encoder (an implicit joint-state estimator) learns by distilling the teacher's actions.

Every critic sees the privileged state. The baselines use our reward set, not the ones their
papers published (the paper trained them with their own).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch

from legged_fault.config import ConfigError, check_choice, check_positive, check_share
from legged_fault.runners.kickstart import KickstartCfg
from legged_fault.runners.mirror import symmetry_cfg

MIXED_PRECISION = ("off", "on", "auto")
SCHEDULES = ("adaptive", "fixed")
VARIANTS = ("dreamflex", "no_fault_vector", "no_modulation", "oracle", "ftnet", "kim")
FTNET_HISTORY = 50  # observations the FT-Net adaptor reads


@dataclass
class PPOCfg:
    # paper Table II: clip 0.2, gamma 0.99, GAE 0.95, 4 minibatches, lr 1e-3, Adam; the rest legged_gym's
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    num_mini_batches: int = 4
    learning_rate: float = 1e-3
    num_learning_epochs: int = 5
    entropy_coef: float = 0.01
    value_loss_coef: float = 1.0
    max_grad_norm: float = 1.0
    desired_kl: float = 0.01
    schedule: str = "adaptive"  # rsl-rl's: "adaptive" (to desired_kl) or "fixed"

    def __post_init__(self) -> None:
        for name in ("clip_param", "num_mini_batches", "learning_rate", "num_learning_epochs", "value_loss_coef",
                     "max_grad_norm", "desired_kl"):
            check_positive(f"algorithm.ppo.{name}", getattr(self, name))
        for name in ("gamma", "lam"):
            check_share(f"algorithm.ppo.{name}", getattr(self, name))
        # rsl-rl takes any other word for "fixed": a typo would train without the adaptive rate
        check_choice("algorithm.ppo.schedule", self.schedule, SCHEDULES)


@dataclass
class EstimatorCfg:
    latent_dim: int = 16  # DreamWaQ's CENet
    encoder_dims: tuple[int, ...] = (128, 64)
    decoder_dims: tuple[int, ...] = (64, 128)
    modulation_dims: tuple[int, ...] = (64,)
    kl_weight: float = 0.1  # beta of the beta-VAE (ours: the paper gives none)
    learning_rate: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("latent_dim", "learning_rate"):
            check_positive(f"algorithm.estimator.{name}", getattr(self, name))


@dataclass
class ModelCfg:
    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)  # paper / DreamWaQ, ELU
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    init_noise_std: float = 1.0
    obs_normalization: bool = True  # rsl-rl's empirical normaliser on policy and estimator inputs

    def __post_init__(self) -> None:
        check_positive("algorithm.model.init_noise_std", self.init_noise_std)


@dataclass
class AlgorithmCfg:
    num_steps_per_env: int = 24
    save_interval: int = 50
    # append the left-right mirrored samples to every PPO (and estimator) minibatch (runners/mirror.py);
    # off in the paper; not for the distilled `kim` student
    mirror_augmentation: bool = False
    # bfloat16 autocast of every update's forward passes and losses (rsl-rl's use_mixed_precision,
    # which EstimatorPPO extends to the estimator); weights, gradients, Adam and the rollout stay
    # float32. `auto`: on where the device multiplies bfloat16 natively (see use_bfloat16)
    mixed_precision: str = "off"
    # a trained teacher's actions as a second target on the samples of chosen faults (runners/kickstart.py)
    kickstart: KickstartCfg = field(default_factory=KickstartCfg)
    ppo: PPOCfg = field(default_factory=PPOCfg)
    estimator: EstimatorCfg = field(default_factory=EstimatorCfg)
    model: ModelCfg = field(default_factory=ModelCfg)

    def __post_init__(self) -> None:
        check_choice("algorithm.mixed_precision", self.mixed_precision, MIXED_PRECISION)
        for name in ("num_steps_per_env", "save_interval"):
            check_positive(f"algorithm.{name}", getattr(self, name))


def use_bfloat16(setting: str, device: str) -> bool:
    """Resolve `mixed_precision` on a device. `auto` takes a CUDA GPU with bfloat16 support, or a
    CPU that multiplies bfloat16 natively: AMX tiles or AVX512-BF16 (a 6144 x 512 by 512 x 256
    product 2.3x faster than float32 on a 2-core AMD EPYC with AVX512-BF16). Elsewhere bfloat16 is
    emulated and several times slower."""
    if setting != "auto":
        return setting == "on"
    if torch.device(device).type == "cuda":
        return torch.cuda.is_bf16_supported()
    return torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()


def check_variant(name: str) -> None:
    if name not in VARIANTS:
        raise ConfigError(f"unknown variant {name!r}; allowed: {', '.join(VARIANTS)}")


def phases(variant: str) -> tuple[str, ...]:
    return ("teacher", "student") if variant == "kim" else ("rl",)


def history_length(variant: str) -> int | None:
    """The observation frames a variant fixes (ftnet's adaptor reads 50); None: the task's own."""
    return FTNET_HISTORY if variant == "ftnet" else None


def _mlp(cfg: ModelCfg, hidden: tuple[int, ...], stochastic: bool, init_std: float | None = None) -> dict:
    out = {"hidden_dims": list(hidden), "activation": cfg.activation, "obs_normalization": cfg.obs_normalization}
    if stochastic:
        out["distribution_cfg"] = {"class_name": "GaussianDistribution",
                                   "init_std": cfg.init_noise_std if init_std is None else init_std}
    return out


def train_cfg(variant: str, cfg: AlgorithmCfg, phase: str = "rl", device: str = "cpu") -> dict:
    """The rsl-rl train config of a variant (and phase, for `kim`) on a device."""
    check_variant(variant)
    m, est = cfg.model, cfg.estimator
    mixed = use_bfloat16(cfg.mixed_precision, device)
    critic = {"class_name": "rsl_rl.models:MLPModel", **_mlp(m, m.critic_hidden_dims, False)}
    actor: dict = {"class_name": "rsl_rl.models:MLPModel", **_mlp(m, m.actor_hidden_dims, True)}
    algorithm = {"class_name": "legged_fault.runners.mirror:MirrorPPO", **asdict(cfg.ppo), "use_mixed_precision": mixed}
    obs_groups = {"actor": ["policy"], "critic": ["privileged"]}
    femnet = {"class_name": "legged_fault.modules.femnet:FEMNet", "latent_dim": est.latent_dim,
              "encoder_dims": list(est.encoder_dims), "decoder_dims": list(est.decoder_dims),
              "modulation_dims": list(est.modulation_dims), "kl_weight": est.kl_weight,
              "activation": m.activation}
    estimators = {
        "dreamflex": femnet,
        "no_fault_vector": femnet | {"estimate_fault": False, "modulate": False},
        "no_modulation": femnet | {"modulate": False},
        "ftnet": {"class_name": "legged_fault.modules.femnet:FTNetAdaptor", "activation": m.activation},
    }
    if cfg.kickstart.teacher and variant not in estimators:
        raise ConfigError(f"algorithm.kickstart is for the variants with an estimator ({', '.join(estimators)}), "
                          f"not {variant!r}")
    if variant in estimators:
        actor = actor | {"class_name": "legged_fault.modules.actors:EstimatorActor", "estimator": estimators[variant]}
        algorithm = algorithm | {"class_name": "legged_fault.runners.estimator_ppo:EstimatorPPO",
                                 "estimator_learning_rate": est.learning_rate}
        if cfg.kickstart.teacher:
            algorithm["kickstart"] = asdict(cfg.kickstart)
    elif variant == "oracle" or phase == "teacher":
        obs_groups["actor"] = ["policy", "privileged"]
    if cfg.mirror_augmentation:
        algorithm["symmetry_cfg"] = symmetry_cfg()
    result = {"num_steps_per_env": cfg.num_steps_per_env, "save_interval": cfg.save_interval,
              "obs_groups": obs_groups, "actor": actor, "critic": critic, "algorithm": algorithm,
              "logger": "tensorboard"}
    if phase == "student":
        student = {"class_name": "legged_fault.modules.actors:HistoryEncoderActor", "latent_dim": est.latent_dim,
                   "encoder_dims": list(est.encoder_dims), **_mlp(m, m.actor_hidden_dims, True, init_std=0.1)}
        teacher = {"class_name": "rsl_rl.models:MLPModel", **_mlp(m, m.actor_hidden_dims, True)}
        result |= {
            "obs_groups": {"student": ["policy"], "teacher": ["policy", "privileged"]},
            "student": student, "teacher": teacher,
            "algorithm": {"class_name": "rsl_rl.algorithms:Distillation", "num_learning_epochs": 1,
                          "learning_rate": cfg.ppo.learning_rate, "max_grad_norm": cfg.ppo.max_grad_norm,
                          "gradient_length": cfg.num_steps_per_env,  # one backward per rollout
                          "use_mixed_precision": mixed},
        }
        del result["actor"], result["critic"]
    return result
