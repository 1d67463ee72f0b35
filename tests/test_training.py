"""FEMNet, EstimatorPPO and the runner: shapes, losses, targets, PPO ratio, checkpoints, resume, gloo."""

from __future__ import annotations

import contextlib
import copy
import os
import re
import socket
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from legged_fault import cli
from legged_fault.config import ConfigError, to_plain
from legged_fault.envs.locomotion_env import FaultLocomotionEnv
from legged_fault.modules.femnet import FEMNet, FTNetAdaptor, Targets
from legged_fault.runners.estimator_ppo import NEXT_OBS, EstimatorPPO, fault_metrics
from legged_fault.runners.mirror import MirrorPPO
from legged_fault.runners.policy_io import load_policy
from legged_fault.runners.runner import FaultRunner, collect
from legged_fault.runners.variants import VARIANTS, AlgorithmCfg, phases, train_cfg
from legged_fault.train import TrainCfg, checkpoints, load_experiment, resume_cfg, task_overrides, train

SMALL = {
    "task.sim.num_envs": 16, "task.sim.threads": 1, "task.terrain.preset": "flat", "max_iterations": 2,
    "algorithm.model.actor_hidden_dims": (64, 64), "algorithm.model.critic_hidden_dims": (64, 64),
    "algorithm.num_steps_per_env": 8, "algorithm.save_interval": 1,
}


def small_cfg(tmp_path, variant: str = "dreamflex", **extra) -> TrainCfg:
    return load_experiment("cpu", SMALL | {"variant": variant, "log_dir": str(tmp_path / variant)} | extra)


def make_runner(cfg: TrainCfg, phase: str = "rl", log_dir=None) -> FaultRunner:
    env = FaultLocomotionEnv(cfg.task)
    return FaultRunner(env, train_cfg(cfg.variant, cfg.algorithm, phase), log_dir, "cpu", cfg.variant, phase)


def rollout(runner: FaultRunner) -> None:
    collect(runner.alg, runner.env, runner.cfg["num_steps_per_env"])


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_variant_builds_and_acts(tmp_path, variant):
    cfg = small_cfg(tmp_path, variant)
    for phase in phases(variant):
        runner = make_runner(cfg, phase)
        obs = runner.env.get_observations()
        policy = runner.alg.get_policy()
        assert policy(obs).shape == (16, 12)
        if phase != "student":
            assert runner.alg.critic(obs).shape == (16, 1)
        expected_extra = {"dreamflex": 3 + 12 + 16, "no_fault_vector": 3 + 16, "no_modulation": 3 + 12 + 16,
                          "ftnet": 3 + 12, "oracle": obs["privileged"].shape[1], "kim": None}[variant]
        if expected_extra is not None:
            assert policy.mlp[0].in_features == 45 + expected_extra
        if variant == "ftnet":
            assert obs["history"].shape == (16, 50 * 45)


def test_estimator_loss_falls_on_a_fixed_batch():
    torch.manual_seed(0)
    net = FEMNet(history_dim=6 * 45)
    history = torch.randn(512, 6 * 45)
    mixing = torch.randn(8, 45) / 8**0.5  # o_{t+1} on an 8-d manifold: within the 16-d latent's reach
    targets = Targets(lin_vel=history[:, :3] * 0.5, fault=(history[:, 3:15] > 1.0).float(),
                      next_obs=history[:, :8] @ mixing)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    first = None
    for _ in range(300):
        parts = net.losses(net(history), targets)
        loss = net.total(parts)
        first = parts if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    for key in ("lin_vel_mse", "fault_bce", "recon"):
        assert parts[key].item() < 0.5 * first[key].item(), key


def test_ftnet_adaptor_reads_the_newest_frames():
    """A stride-4 window over 50 frames leaves 2 out: they must be the oldest, not o_t and o_{t-1}."""
    torch.manual_seed(0)
    net = FTNetAdaptor(history_dim=50 * 45)
    history = torch.randn(8, 50 * 45)
    base = net(history).lin_vel
    for frame, seen in ((0, True), (1, True), (47, True), (48, False), (49, False)):
        moved = history.clone()
        moved[:, frame * 45:(frame + 1) * 45] += 1.0  # newest first: frame 0 is o_t
        changed = (net(moved).lin_vel - base).abs().max().item() > 0
        assert changed == seen, frame


def test_ftnet_adaptor_computes_the_convolutions_it_holds():
    """Its first convolution reads the stored layout as a channels-last image: the same numbers as
    the Conv1d stack run on (n, channels, time), values and weight gradients."""
    torch.manual_seed(0)
    net = FTNetAdaptor(history_dim=50 * 45)
    history = torch.randn(16, 50 * 45)
    est = net(history)
    out = torch.cat([est.lin_vel, est.fault_logits], 1)
    ours = torch.autograd.grad(out.square().sum(), list(net.parameters()))
    reference = net.head(net.conv(history.view(16, 50, 45).transpose(1, 2)))
    theirs = torch.autograd.grad(reference.square().sum(), list(net.parameters()))
    torch.testing.assert_close(out, reference, rtol=1e-5, atol=1e-6)
    for a, b in zip(ours, theirs):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


def test_fault_loss_is_bce_on_logits():
    net = FEMNet(history_dim=45)
    est = net(torch.zeros(4, 45))
    est.fault_logits = torch.tensor([[40.0, -40.0] + [0.0] * 10] * 4)  # beyond float32 sigmoid saturation
    truth = torch.tensor([[0.0, 1.0] + [0.0] * 10] * 4)
    bce = net.losses(est, Targets(torch.zeros(4, 3), truth, torch.zeros(4, 45)))["fault_bce"]
    # probabilities would round to exactly 0/1 and give log(0); logits give the exact value
    expected = (40.0 + 40.0 + 10 * torch.log(torch.tensor(2.0))) / 12
    assert torch.isfinite(bce) and bce.item() == pytest.approx(expected.item(), rel=1e-5)
    assert bce.item() == pytest.approx(F.binary_cross_entropy_with_logits(est.fault_logits, truth).item())


def test_fault_metrics_on_known_cases():
    truth = torch.tensor([[0.0] * 5 + [1.0] + [0.0] * 6, [0.0] * 12])
    perfect = fault_metrics(truth.clone(), truth)
    assert perfect["fault_f1"] == 1.0 and perfect["fault_exact"] == 1.0
    wrong = fault_metrics(torch.roll(truth, 1, dims=1), truth)  # the fault on the wrong joint
    assert wrong["fault_f1"] == 0.0 and wrong["fault_exact"] == 0.5


def test_reconstruction_target_is_the_next_observation_of_the_same_env(tmp_path):
    cfg = small_cfg(tmp_path, **{"task.episode_length": 0.1})  # time-outs every 5 steps
    runner = make_runner(cfg)
    rollout(runner)
    st = runner.alg.storage
    nxt, policy, dones = st.observations[NEXT_OBS], st.observations["policy"], st.dones.squeeze(-1).bool()
    assert dones.any() and (~dones[:-1]).any()
    same = ~dones[:-1]
    torch.testing.assert_close(nxt[:-1][same], policy[1:][same])  # the next storage row
    # where the env reset, the target is the terminal observation, not the new episode's first one
    ended = dones[:-1]
    assert not torch.allclose(nxt[:-1][ended], policy[1:][ended])


def film(alg: EstimatorPPO) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in alg.actor.estimator.film.state_dict().items()}


@pytest.mark.parametrize("mixed", [False, True])
def test_ppo_ratio_starts_at_one_with_a_trained_film(tmp_path, mixed):
    runner = make_runner(small_cfg(tmp_path, **{"algorithm.mixed_precision": "on" if mixed else "off"}))
    rollout(runner)
    runner.alg.update()  # FiLM leaves the identity: the rollout and the update must still agree on it
    assert film(runner.alg)["2.weight"].abs().sum() > 0
    rollout(runner)
    st, actor = runner.alg.storage, runner.alg.actor
    obs = st.observations.flatten(0, 1)
    with torch.autocast("cpu", torch.bfloat16, enabled=mixed):  # as the update recomputes it
        actor(obs, stochastic_output=True)
        log_prob = actor.get_output_log_prob(st.actions.flatten(0, 1)).float()
    # bfloat16 keeps 8 bits of the action mean: the ratio then starts within 2% of 1, not exactly
    tol = 2e-2 if mixed else 1e-5
    torch.testing.assert_close(log_prob, st.actions_log_prob.flatten(0, 1).squeeze(-1), atol=tol, rtol=0)
    assert mixed == (not torch.equal(log_prob, st.actions_log_prob.flatten(0, 1).squeeze(-1)))


def test_film_learns_from_the_ppo_loss_which_stops_at_the_estimates(tmp_path):
    runner = make_runner(small_cfg(tmp_path))
    alg: EstimatorPPO = runner.alg
    rollout(runner)
    before = film(alg)
    for p in alg.actor.parameters():
        p.grad = None
    for _ in range(3):  # PPO's own update, three times over the same stored batch
        MirrorPPO.update(alg)
    # the PPO loss's gradient on every encoder and head parameter is exactly zero (none reaches them)
    for name, p in alg.actor.estimator.named_parameters():
        if not name.startswith("film."):
            assert p.grad is None or not p.grad.any(), name
    after = film(alg)
    assert all(not torch.equal(before[k], after[k]) for k in before)  # every FiLM tensor moved


@pytest.mark.parametrize("variant", ["dreamflex", "ftnet"])
def test_estimates_held_over_ppos_epochs_leave_the_update_bit_for_bit(tmp_path, monkeypatch, variant):
    """PPO's epochs reuse each minibatch's estimates (EstimatorActor.holding_estimates): one update
    is then exactly the one that recomputes them, with fewer estimator passes."""
    runner = make_runner(small_cfg(tmp_path, variant))
    alg, actor = runner.alg, runner.alg.actor
    rollout(runner)
    start = copy.deepcopy(alg.save())
    passes = []
    estimate = actor.estimate
    monkeypatch.setattr(actor, "estimate", lambda obs: passes.append(obs.batch_size[0]) or estimate(obs))

    def update() -> tuple[dict, int]:
        alg.load(copy.deepcopy(start), None, True)
        passes.clear()
        torch.manual_seed(0)
        alg.update()
        return copy.deepcopy(alg.save()), len(passes)

    held, held_passes = update()
    monkeypatch.setattr(type(actor), "holding_estimates", lambda self: contextlib.nullcontext())
    fresh, fresh_passes = update()
    cfg = runner.cfg["algorithm"]
    epochs, minibatches = cfg["num_learning_epochs"], cfg["num_mini_batches"]
    # PPO's passes: one per minibatch instead of one per minibatch and epoch; the estimator's own stay
    assert fresh_passes - held_passes == (epochs - 1) * minibatches
    for part in ("actor_state_dict", "critic_state_dict"):
        assert held[part].keys() == fresh[part].keys()
        for key in held[part]:
            assert torch.equal(held[part][key], fresh[part][key]), (part, key)


@pytest.mark.parametrize("variant", ["dreamflex", "ftnet"])
def test_histories_held_over_an_updates_epochs_leave_it_bit_for_bit(tmp_path, monkeypatch, variant):
    """An update normalises each minibatch's history once (holding_histories), not in every epoch:
    the update is exactly the one that normalises anew."""
    runner = make_runner(small_cfg(tmp_path, variant))
    alg, actor = runner.alg, runner.alg.actor
    rollout(runner)
    start = copy.deepcopy(alg.save())
    normalised = []
    forward = actor.obs_normalizer.forward
    monkeypatch.setattr(actor.obs_normalizer, "forward", lambda x: normalised.append(x.shape) or forward(x))

    def update() -> tuple[dict, int]:
        alg.load(copy.deepcopy(start), None, True)
        normalised.clear()
        torch.manual_seed(0)
        alg.update()
        return copy.deepcopy(alg.save()), sum(len(shape) == 3 for shape in normalised)  # histories: (n, H, 45)

    held, held_calls = update()
    monkeypatch.setattr(type(actor), "holding_histories", lambda self: contextlib.nullcontext())
    fresh, fresh_calls = update()
    cfg = runner.cfg["algorithm"]
    epochs, minibatches = cfg["num_learning_epochs"], cfg["num_mini_batches"]
    # PPO's estimates are held already (one history per minibatch); the estimator's own steps now
    # normalise each minibatch once, not once per epoch
    assert (held_calls, fresh_calls) == (2 * minibatches, (1 + epochs) * minibatches)
    for part in ("actor_state_dict", "critic_state_dict", "estimator_optimizer_state_dict"):
        assert held[part].keys() == fresh[part].keys()
        for key in held[part]:
            if isinstance(held[part][key], torch.Tensor):
                assert torch.equal(held[part][key], fresh[part][key]), (part, key)


def test_film_starts_as_the_identity(tmp_path):
    runner = make_runner(small_cfg(tmp_path))
    actor, obs = runner.alg.actor, runner.env.get_observations()
    est = actor.estimate(obs)
    torch.testing.assert_close(actor.estimator.features(est), torch.cat([est.lin_vel, est.fault_prob, est.z_mean], 1),
                               rtol=0, atol=0)


def test_mixed_precision_auto_takes_bfloat16_only_where_the_cpu_multiplies_it_natively(monkeypatch):
    cfg = AlgorithmCfg(mixed_precision="auto")
    for amx, avx512_bf16 in ((False, False), (True, False), (False, True), (True, True)):
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda amx=amx: amx)
        monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda v=avx512_bf16: v)
        native = amx or avx512_bf16
        assert train_cfg("dreamflex", cfg, device="cpu")["algorithm"]["use_mixed_precision"] is native
        assert train_cfg("kim", cfg, "student", device="cpu")["algorithm"]["use_mixed_precision"] is native
    assert train_cfg("dreamflex", AlgorithmCfg(mixed_precision="off"))["algorithm"]["use_mixed_precision"] is False
    assert train_cfg("dreamflex", AlgorithmCfg(mixed_precision="on"))["algorithm"]["use_mixed_precision"] is True


def test_mixed_precision_runs_the_update_in_bfloat16_and_the_rollout_in_float32(tmp_path):
    runner = make_runner(small_cfg(tmp_path, **{"algorithm.mixed_precision": "on"}))
    alg: EstimatorPPO = runner.alg
    nets = {"actor": alg.actor.mlp, "critic": alg.critic.mlp, "estimator": alg.actor.estimator.encoder}
    seen: dict[str, set] = {}
    for name, net in nets.items():
        net.register_forward_hook(lambda module, args, out, name=name: seen.setdefault(name, set()).add(out.dtype))
    rollout(runner)
    assert seen == {"actor": {torch.float32}, "critic": {torch.float32}, "estimator": {torch.float32}}
    seen.clear()
    before = {k: v.clone() for k, v in alg.actor.estimator.state_dict().items()}
    losses = alg.update()
    assert seen == {"actor": {torch.bfloat16}, "critic": {torch.bfloat16}, "estimator": {torch.bfloat16}}
    assert all(torch.isfinite(torch.tensor(v)) for v in losses.values() if v is not None)
    params = [*alg.actor.parameters(), *alg.critic.parameters()]
    assert all(p.dtype == torch.float32 for p in params)  # the weights and Adam's state stay float32
    moments = [t for state in alg.optimizer.state.values() for t in state.values() if t.is_floating_point()]
    assert moments and all(t.dtype == torch.float32 for t in moments)
    assert any(not torch.equal(before[k], v) for k, v in alg.actor.estimator.state_dict().items())


def test_estimator_is_trained_by_its_own_loss_only_and_film_by_ppo(tmp_path):
    runner = make_runner(small_cfg(tmp_path))
    alg: EstimatorPPO = runner.alg
    film_params = set(alg.actor.estimator.film.parameters())
    own = set(alg.actor.estimator.parameters()) - film_params
    ppo_params = {p for group in alg.optimizer.param_groups for p in group["params"]}
    estimator_params = {p for g in alg.estimator_optimizer.param_groups for p in g["params"]}
    assert film_params and film_params <= ppo_params and not film_params & estimator_params
    assert not own & ppo_params and own == estimator_params
    before = {k: v.clone() for k, v in alg.actor.estimator.state_dict().items()}
    rollout(runner)
    losses = alg.update()
    assert {"fault_bce", "lin_vel_mse", "recon", "kl", "surrogate", "value"} <= losses.keys()
    changed = {k for k, v in alg.actor.estimator.state_dict().items() if not torch.equal(before[k], v)}
    assert {"encoder.0.weight", "fault_head.weight", "z_head.weight", "film.2.weight"} <= changed
    # FiLM's tensors stay in the checkpoint's actor_state_dict, by name
    assert {"estimator.film.0.weight", "estimator.film.2.bias"} <= alg.save()["actor_state_dict"].keys()


@pytest.mark.parametrize("variant", ["no_modulation", "no_fault_vector"])
def test_the_ablations_carry_no_film(tmp_path, variant):
    actor = make_runner(small_cfg(tmp_path, variant)).alg.actor
    assert actor.estimator.film is None and not actor.estimator.policy_parameters()
    assert not any("film" in name for name in actor.state_dict())


def logged_modulation(runner: FaultRunner) -> tuple[float, float]:
    """Mean |gamma_1|, |gamma_2| over one rollout step, as the training log shows them."""
    with torch.inference_mode():
        runner.alg.act(runner.env.get_observations())
        obs, rewards, dones, extras = runner.env.step(runner.alg.transition.actions)
        runner.alg.process_env_step(obs, rewards, dones, extras)
    return float(extras["log"]["Modulation/gamma1_abs"]), float(extras["log"]["Modulation/gamma2_abs"])


def test_modulation_is_logged_and_leaves_the_identity(tmp_path):
    runner = make_runner(small_cfg(tmp_path))
    assert logged_modulation(runner) == (1.0, 0.0)
    runner.alg.storage.clear()
    rollout(runner)
    runner.alg.update()
    gamma_1, gamma_2 = logged_modulation(runner)
    assert gamma_1 != 1.0 and gamma_2 > 0.0


def test_true_inputs_replace_the_estimates_the_policy_is_fed(tmp_path):
    runner = make_runner(small_cfg(tmp_path))
    actor, obs = runner.alg.actor, runner.env.get_observations()
    n, est = actor.obs_dim, actor.estimate(obs)
    estimated = actor.get_latent(obs)
    actor.true_inputs = frozenset({"fault"})
    fed = actor.get_latent(obs)
    assert torch.equal(fed[:, : n + 3], estimated[:, : n + 3])  # o_t and the velocity estimate
    assert torch.equal(fed[:, n + 3 : n + 15], obs["fault"]) and obs["fault"].any()
    assert torch.allclose(fed[:, n + 15 :], actor.estimator.modulated(est.z_mean, obs["fault"]))  # FiLM of the truth
    actor.true_inputs = frozenset({"lin_vel", "fault"})
    assert torch.equal(actor.get_latent(obs)[:, n : n + 3], obs["base_lin_vel"])


@pytest.mark.parametrize("variant", VARIANTS)
def test_two_iterations_then_resume_continue_the_count(tmp_path, variant):
    cfg = small_cfg(tmp_path, variant)
    finals = train(cfg)
    assert [p.name for p in finals] == ["model_1.pt"] * len(phases(variant))
    run = tmp_path / variant
    assert (run / "config.yaml").is_file() and "legged_fault" in (run / "version.txt").read_text()
    # the resolved config is an experiment file of its own: it gives back this run's config
    assert to_plain(load_experiment(str(run / "config.yaml"))) == to_plain(cfg)
    assert list(run.glob("events.out.tfevents*"))
    # the resume takes the run's settings from its config.yaml, not the default experiment's (1024 envs)
    assert cli.main(["train", "--log-dir", str(run), "--resume", "--max-iterations", "2"]) == 0
    names = [p.name for p in checkpoints(str(run))]
    assert names == ["model_0.pt", "model_1.pt", "model_2.pt", "model_3.pt"]  # no iteration repeated
    assert not list(run.glob("config_until_*"))  # the same settings: one config
    assert load_experiment(str(run / "config.yaml")).max_iterations == 4  # the run's total from now on
    if variant == "kim":  # the teacher is not trained again once its student has begun
        assert [p.name for p in checkpoints(str(run / "teacher"))] == ["model_0.pt", "model_1.pt"]
    ckpt = torch.load(run / "model_3.pt", weights_only=False)
    assert ckpt["iter"] == 3 and ckpt["variant"] == variant
    assert "failure" in ckpt["env_state"]
    if variant in ("dreamflex", "no_fault_vector", "no_modulation", "ftnet"):
        assert "estimator_optimizer_state_dict" in ckpt


def test_a_checkpoint_without_the_env_step_count_resumes_at_its_iteration(tmp_path):
    cfg = small_cfg(tmp_path)
    train(cfg)
    steps = cfg.algorithm.num_steps_per_env
    last = tmp_path / "dreamflex" / "model_1.pt"
    ckpt = torch.load(last, weights_only=False)
    assert ckpt["env_state"]["steps"] == 2 * steps  # iterations 0 and 1
    del ckpt["env_state"]["steps"]  # as written before the count was saved
    torch.save(ckpt, last)
    train(small_cfg(tmp_path, max_iterations=4), resume=True)
    assert torch.load(tmp_path / "dreamflex" / "model_3.pt", weights_only=False)["env_state"]["steps"] == 4 * steps


def test_a_killed_run_resumes_to_its_planned_iterations_and_no_further(tmp_path, capsys):
    train(small_cfg(tmp_path, max_iterations=3))
    run = tmp_path / "dreamflex"
    (run / "model_2.pt").unlink()  # killed after iteration 1
    assert cli.main(["train", "--log-dir", str(run), "--resume"]) == 0
    assert [p.name for p in checkpoints(str(run))] == ["model_0.pt", "model_1.pt", "model_2.pt"]
    assert (torch.load(run / "model_2.pt", weights_only=False)["env_state"]["steps"]
            == 3 * SMALL["algorithm.num_steps_per_env"])
    capsys.readouterr()
    assert cli.main(["train", "--log-dir", str(run), "--resume"]) == 2
    assert capsys.readouterr().err == (f"legged-fault: error: {run} has trained its 3 iterations: "
                                       "pass --max-iterations K to train K more\n")
    assert cli.main(["train", "--log-dir", str(tmp_path / "none"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err


def test_kim_killed_in_either_phase_resumes_where_it_stopped(tmp_path):
    cfg = small_cfg(tmp_path, "kim")
    train(cfg)
    run = tmp_path / "kim"
    (run / "teacher" / "model_1.pt").unlink()  # killed in the teacher phase
    for ckpt in checkpoints(str(run)):
        ckpt.unlink()
    train(small_cfg(tmp_path, "kim"), resume=True)
    assert [p.name for p in checkpoints(str(run / "teacher"))] == ["model_0.pt", "model_1.pt"]
    assert [p.name for p in checkpoints(str(run))] == ["model_0.pt", "model_1.pt"]
    teacher = (run / "teacher" / "model_1.pt").stat().st_mtime_ns
    (run / "model_1.pt").unlink()  # killed in the student phase: the teacher is done
    assert [p.name for p in train(small_cfg(tmp_path, "kim"), resume=True)] == ["model_1.pt", "model_1.pt"]
    assert (run / "teacher" / "model_1.pt").stat().st_mtime_ns == teacher
    assert (run / "model_1.pt").is_file()


def test_a_resume_with_changed_settings_says_so_and_keeps_the_earlier_config(tmp_path, capsys):
    train(small_cfg(tmp_path))
    capsys.readouterr()
    run = tmp_path / "dreamflex"
    assert cli.main(["train", "--log-dir", str(run), "--resume", "--max-iterations", "1",
                     "--set", "task.rewards.terms.foot_clearance.weight=-1"]) == 0
    out = capsys.readouterr().out
    assert "resuming with changed settings: task.rewards.terms.foot_clearance.weight: -0.5 -> -1.0\n" in out
    weight = lambda name: load_experiment(str(run / name)).task.rewards.terms["foot_clearance"].weight  # noqa: E731
    assert weight("config_until_1.yaml") == -0.5 and weight("config.yaml") == -1.0


def test_a_resume_on_other_code_keeps_the_version_the_earlier_iterations_ran(tmp_path):
    train(small_cfg(tmp_path))
    run = tmp_path / "dreamflex"
    current = (run / "version.txt").read_text()
    train(small_cfg(tmp_path, max_iterations=3), resume=True)
    assert not list(run.glob("version_until_*"))  # the same code: one version.txt
    (run / "version.txt").write_text("legged_fault 0.1.0\ncommit 0123abc\n")  # as if trained on another commit
    train(small_cfg(tmp_path, max_iterations=4), resume=True)
    assert (run / "version_until_2.txt").read_text() == "legged_fault 0.1.0\ncommit 0123abc\n"
    assert (run / "version.txt").read_text() == current


def test_checkpoint_of_another_variant_or_layout_is_refused(tmp_path, capsys):
    cfg = small_cfg(tmp_path, "dreamflex")
    train(cfg)
    run = str(tmp_path / "dreamflex")
    assert cli.main(["train", "--log-dir", run, "--resume", "--variant", "no_modulation", "--max-iterations", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search("variant 'dreamflex'.*not 'no_modulation'", err)
    # refused before the run folder changes: its config still says what its checkpoints are
    assert load_experiment(run + "/config.yaml").variant == "dreamflex" and not list(Path(run).glob("config_until_*"))
    longer = small_cfg(tmp_path, "dreamflex", **{"task.observations.history_length": 7})
    env = FaultLocomotionEnv(longer.task)
    with pytest.raises(ConfigError, match="expects observation groups"):
        load_policy(str(tmp_path / "dreamflex" / "model_1.pt"), env)


def test_fresh_run_refuses_to_overwrite_checkpoints(tmp_path):
    train(small_cfg(tmp_path))
    with pytest.raises(ConfigError, match="already holds checkpoints"):
        train(small_cfg(tmp_path))


def test_loaded_checkpoint_acts_deterministically(tmp_path):
    train(small_cfg(tmp_path))
    env = FaultLocomotionEnv(small_cfg(tmp_path).task)
    policy = load_policy(str(tmp_path / "dreamflex" / "model_1.pt"), env)
    obs = env.get_observations()
    first, second = policy.act(obs), policy.act(obs)
    assert torch.equal(first, second) and first.shape == (16, 12)
    est = policy.estimates(obs)
    assert est["fault"].shape == (16, 12) and ((est["fault"] >= 0) & (est["fault"] <= 1)).all()


@pytest.mark.parametrize("argv, words", [
    (["--variant", "dreamflx"], ["unknown variant", "dreamflex", "kim"]),
    (["--set", "algorithm.ppo.learnin_rate=1e-3"], ["unknown config key", "learning_rate"]),
    (["--num-envs", "0"], ["num_envs"]),
    (["--experiment", "nosuch"], ["unknown experiment", "cpu", "paper"]),
    (["--set", "algorithm.mixed_precision=fast"], ["mixed_precision", "off, on, auto"]),
    (["--set", "task.faults.pacing=per_kind"], ["--set sets task.faults.pacing=per_kind", "no longer has", "joint"]),
    (["--set", "algorithm.ppo.num_learning_epochs=0"], ["algorithm.ppo.num_learning_epochs", "> 0", "got 0"]),
    (["--set", "algorithm.ppo.gamma=1.5"], ["algorithm.ppo.gamma", "[0, 1]"]),
    (["--set", "algorithm.ppo.schedule=adaptiv"], ["algorithm.ppo.schedule", "adaptive, fixed"]),
    (["--set", "algorithm.num_steps_per_env=0"], ["algorithm.num_steps_per_env", "> 0"]),
    (["--set", "algorithm.estimator.latent_dim=0"], ["algorithm.estimator.latent_dim", "> 0"]),
    (["--seed", "3", "--set", "task.seed=4"], ["task.seed is 4", "from seed (3"]),
    (["--set", "task.device=cuda"], ["task.device", "from device"]),
    (["--set", "task.faults.update_interval=48"], ["task.faults.update_interval", "algorithm.num_steps_per_env"]),
    (["--variant", "ftnet", "--set", "task.observations.history_length=6"],
     ["task.observations.history_length is 6", "from variant ('ftnet' gives 50)"]),
    (["--set", "task.sim.seed=1"], ["unknown config key 'task.sim.seed'"]),
])
def test_train_rejects_bad_input_in_one_line(capsys, argv, words):
    assert cli.main(["train", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


def test_a_run_derives_its_task_settings_from_its_own(tmp_path):
    cfg = small_cfg(tmp_path, "ftnet", seed=5, **{"algorithm.num_steps_per_env": 6})
    assert (cfg.task.seed, cfg.task.device, cfg.task.faults.update_interval) == (5, "cpu", 6)
    assert cfg.task.observations.history_length == 50  # the variant's, in one place
    assert small_cfg(tmp_path, seed=5, **{"task.seed": 5}).task.seed == 5  # the derived value itself is no conflict
    assert small_cfg(tmp_path, **{"task.observations.history_length": 7}).task.observations.history_length == 7


def test_a_resume_derives_the_task_settings_from_the_changed_sources(tmp_path):
    folder = str(tmp_path / "run")
    train(small_cfg(tmp_path, **{"log_dir": folder, "max_iterations": 1}))
    cfg = resume_cfg(folder, {"seed": "7", "algorithm.num_steps_per_env": "4"}, more=1)
    assert (cfg.task.seed, cfg.task.faults.update_interval) == (7, 4)
    held, old = Path(folder, "config.yaml").read_text(), str(tmp_path / "old.yaml")

    def earlier_version(climb: str) -> None:  # its config.yaml, with two keys this version retired
        Path(old).write_text(held.replace("  sim:\n", "  sim:\n    seed: 3\n", 1)
                             .replace("task:\n", f"task:\n  straight_commands_climb: {climb}\n", 1))

    earlier_version("true")  # at the value this version always runs, or derived (the simulator's seed): dropped
    assert load_experiment(old, given=()).task.sim.num_envs == 16
    earlier_version("false")  # at another: a resume could not reproduce it
    with pytest.raises(ConfigError, match="straight_commands_climb=False, a setting this version no longer"):
        load_experiment(old, given=())
    # under --set, its text is read as a value of its type: "on" is the clip this version always runs
    earlier_version("true")
    assert load_experiment(old, {"task.rewards.only_positive": "on"}, given=()).task.sim.num_envs == 16
    with pytest.raises(ConfigError, match="sets task.rewards.only_positive=False, a setting this version no longer"):
        load_experiment(old, {"task.rewards.only_positive": "off"}, given=())


def test_a_task_set_screens_retired_keys_as_a_run_does():
    # eval, rollout, play and bench env take TaskCfg keys, without the `task.` prefix
    assert task_overrides(["rewards.fall_penalty=0", "sim.threads=1", "sim.seed=4"]) == ["sim.threads=1",
                                                                                       "sim.seed=4"]
    with pytest.raises(ConfigError, match=r"--set sets rewards.fall_penalty=0.5, a setting this version no longer "
                                          r"has \(it always runs 0.0\)"):
        task_overrides(["rewards.fall_penalty=0.5"])


def test_every_experiment_sets_its_own_iteration_count(tmp_path):
    (tmp_path / "bare.yaml").write_text("variant: dreamflex\n")
    with pytest.raises(ConfigError, match="experiment '.*bare.yaml' sets no max_iterations"):
        load_experiment(str(tmp_path / "bare.yaml"))
    assert load_experiment(str(tmp_path / "bare.yaml"), {"max_iterations": 3}).max_iterations == 3
    assert TrainCfg().max_iterations is None  # no default that an experiment could silently inherit


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _gloo_worker(rank: int, world: int, port: int, folder: str) -> None:
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port))
    torch.set_num_threads(1)
    cfg = load_experiment("cpu", SMALL | {"log_dir": folder, "seed": 0})
    cfg.task.seed = rank  # each rank its own envs, as train() builds them
    runner = make_runner(cfg, log_dir=folder if rank == 0 else None)
    runner.learn(2)
    torch.save(runner.alg.get_policy().state_dict(), os.path.join(folder, f"rank{rank}.pt"))
    torch.distributed.destroy_process_group()


def test_two_gloo_processes_end_with_identical_parameters(tmp_path):
    world = 2
    torch.multiprocessing.spawn(_gloo_worker, args=(world, _free_port(), str(tmp_path)), nprocs=world, join=True)
    a, b = (torch.load(tmp_path / f"rank{r}.pt") for r in range(world))
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert any("estimator" in key for key in a)  # FEMNet's own optimizer was reduced too
