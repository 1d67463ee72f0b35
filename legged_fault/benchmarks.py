"""Benchmarks: simulator and task throughput side by side with raw MuJoCo, and the exported policy's latency."""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch
from mujoco import rollout as mjrollout

from legged_fault.config import ConfigError, apply_overrides, check_device, split_pair
from legged_fault.envs.simulator import SimCfg, make_simulator

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_WARM = mujoco.mjtState.mjSTATE_WARMSTART.value
_INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION.value
# the model fields a task draws per env (physics randomisation, gains): a raw replay takes them over
_PER_ENV_FIELDS = ("actuator_gainprm", "actuator_biasprm", "actuator_forcerange", "geom_friction", "body_mass",
                   "body_ipos")


def resolve_threads(threads: int) -> int:
    return threads or len(os.sched_getaffinity(0))


def _progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _rollout_state(model: mujoco.MjModel, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batch state rows (mjSTATE_INTEGRATION) as mujoco.rollout's full physics state and warm start."""
    data = mujoco.MjData(model)
    state = np.empty((len(rows), mujoco.mj_stateSize(model, _FULL)))
    warm = np.empty((len(rows), model.nv))
    for i, row in enumerate(rows):
        mujoco.mj_setState(model, data, row, _INTEGRATION)
        mujoco.mj_getState(model, data, state[i], _FULL)
        mujoco.mj_getState(model, data, warm[i], _WARM)
    return state, warm


class _RawRollout:
    """`mujoco.rollout` with its checks skipped and outputs preallocated: the engine's own pace."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, nstep: int, threads: int):
        self.models = [model] * num_envs
        self.datas = [mujoco.MjData(model) for _ in range(threads)]
        self.pool = mjrollout.Rollout(nthread=threads)
        self.nstep = nstep
        self.state = np.empty((num_envs, nstep, mujoco.mj_stateSize(model, _FULL)))
        self.sensordata = np.empty((num_envs, nstep, model.nsensordata))

    def run(self, rows: np.ndarray, control: np.ndarray) -> tuple[float, np.ndarray]:
        initial_state, warm = _rollout_state(self.models[0], rows)
        return _time(lambda: self._run(initial_state, warm, control))

    def _run(self, initial_state: np.ndarray, warm: np.ndarray, control: np.ndarray) -> np.ndarray:
        self.pool.rollout(
            self.models, self.datas, initial_state, control, skip_checks=True, nstep=self.nstep,
            initial_warmstart=warm, state=self.state, sensordata=self.sensordata,
            control_spec=mujoco.mjtState.mjSTATE_CTRL.value,
        )
        return self.state[:, -1]


class _RawBatch:
    """`mujoco.batch.Batch.rollout` of all substeps in one call: the batch engine's own pace."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, nstep: int, threads: int):
        self.batch = mjbatch.Batch(model, num_envs, nthread=threads)
        self.nstep = nstep
        self.out = {"qpos": np.empty((num_envs, nstep, model.nq))}

    def mirror(self, batch: mjbatch.Batch, fields: tuple[str, ...]) -> None:
        """Take another batch's per-env model fields (friction, mass, gains): the same physics."""
        for name in fields:
            self.batch.expand(name)[:] = batch.expand(name)
        self.batch.set_const()

    def run(self, rows: np.ndarray, control: np.ndarray) -> tuple[float, np.ndarray]:
        self.batch.state[:] = rows
        return _time(lambda: self.batch.rollout(self.nstep, control, record=("qpos",), out=self.out)["qpos"][:, -1])


def _time(fn) -> tuple[float, object]:
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def make_terrain(preset: str, seed: int = 0):
    from legged_fault.envs.terrain import Terrain, TerrainCfg

    return Terrain(TerrainCfg(preset=preset, seed=seed))


def bench_sim(num_envs: int = 1024, threads: int = 0, terrain: str = "flat", trials: int = 5, steps: int = 25,
              as_json: bool = False, overrides: list[str] | None = None) -> dict:
    """Median throughput of our simulator and of raw MuJoCo replaying the same controls."""
    if trials < 1 or steps < 1:
        raise ConfigError(f"trials and steps must be >= 1, got {trials} and {steps}")
    cfg = apply_overrides(SimCfg(num_envs=num_envs, threads=threads), overrides or [])
    nthread = resolve_threads(cfg.threads)
    cfg.threads = nthread
    _progress(f"bench sim: {cfg.num_envs} envs, {nthread} threads, terrain {terrain!r}: building")
    sim = make_simulator(cfg, make_terrain(terrain, 0))
    n, dec = cfg.num_envs, cfg.decimation
    rng = np.random.default_rng(0)
    default = torch.tensor(cfg.robot.default_joint_pos, dtype=torch.float64)
    # actions uniform in [-1, 1] at the usual action scale 0.25 rad: a policy at the start of training
    targets = lambda: default + 0.25 * torch.from_numpy(rng.uniform(-1, 1, (steps, n, 12)))  # noqa: E731
    for q in targets()[:10]:  # leave the spawn transient
        sim.step(q)
    raws = {"rollout": _RawRollout(sim.model, n, steps * dec, nthread),
            "batch": _RawBatch(sim.model, n, steps * dec, nthread)}
    times: dict[str, list[float]] = {"ours": [], "rollout": [], "batch": []}
    deviation = 0.0
    for trial in range(trials):
        q_des = targets()
        start = sim.batch.state.copy()
        unstable = np.zeros(n, dtype=bool)

        def ours(q_des=q_des, unstable=unstable) -> None:
            for q in q_des:
                unstable[:] |= sim.step(q).numpy()

        elapsed, _ = _time(ours)
        times["ours"].append(elapsed)
        ours_qpos = sim.qpos.numpy().copy()
        # our controls per substep: q_des held over the decimation substeps
        control = np.ascontiguousarray(np.repeat(q_des.numpy().transpose(1, 0, 2), dec, axis=1))
        for name, raw in raws.items():
            elapsed, final = raw.run(start, control)
            times[name].append(elapsed)
            final_qpos = final[:, 1 : 1 + sim.model.nq] if name == "rollout" else final
            ok = ~unstable
            deviation = max(deviation, float(np.abs(final_qpos[ok] - ours_qpos[ok]).max(initial=0.0)))
        _progress(f"  trial {trial + 1}/{trials}: ours {n * steps * dec / times['ours'][-1]:,.0f}, "
                  f"rollout {n * steps * dec / times['rollout'][-1]:,.0f}, "
                  f"batch {n * steps * dec / times['batch'][-1]:,.0f} physics steps/s")

    def rates(name: str) -> dict:
        median = statistics.median(times[name])
        return {"physics_steps_per_s": n * steps * dec / median, "policy_steps_per_s": n * steps / median}

    result = {
        "num_envs": n, "threads": nthread, "terrain": terrain, "trials": trials, "policy_steps_per_trial": steps,
        "ours": rates("ours"), "raw_rollout": rates("rollout"), "raw_batch": rates("batch"),
    }
    limit = max(result["raw_rollout"]["physics_steps_per_s"], result["raw_batch"]["physics_steps_per_s"])
    result["ratio"] = result["ours"]["physics_steps_per_s"] / limit
    result["ratio_vs_rollout"] = result["ours"]["physics_steps_per_s"] / result["raw_rollout"]["physics_steps_per_s"]
    result["replay_max_abs_diff"] = deviation
    if as_json:
        print(json.dumps(result))
    else:
        for name in ("ours", "raw_rollout", "raw_batch"):
            r = result[name]
            print(f"{name:12s} {r['physics_steps_per_s']:>12,.0f} physics steps/s "
                  f"{r['policy_steps_per_s']:>10,.0f} policy steps/s")
        print(f"ratio ours / fastest raw: {result['ratio']:.3f}  (vs mujoco.rollout: {result['ratio_vs_rollout']:.3f});"
              f" replay deviation {deviation:.1e}")
    return result


def bench_env(num_envs: int = 1024, threads: int = 0, terrain: str = "curriculum", trials: int = 5, steps: int = 25,
              as_json: bool = False, overrides: list[str] | None = None) -> dict:
    """Median throughput of the full task step and of raw MuJoCo replaying its joint targets."""
    from legged_fault.envs.locomotion_env import FaultLocomotionEnv, TaskCfg
    from legged_fault.envs.terrain import TerrainCfg

    if trials < 1 or steps < 1:
        raise ConfigError(f"trials and steps must be >= 1, got {trials} and {steps}")
    cfg = TaskCfg(terrain=TerrainCfg(preset=terrain))
    cfg.sim.num_envs, cfg.sim.threads = num_envs, threads
    apply_overrides(cfg, overrides or [])
    nthread = cfg.sim.threads = resolve_threads(cfg.sim.threads)
    _progress(f"bench env: {num_envs} envs, {nthread} threads, terrain {terrain!r}: building")
    env = FaultLocomotionEnv(cfg)
    sim, n, dec = env.sim, env.num_envs, env.sim.decimation
    gen = torch.Generator().manual_seed(cfg.seed)
    actions = lambda: 2 * torch.rand(steps, n, 12, generator=gen) - 1  # noqa: E731
    for a in actions()[:10]:
        env.step(a)
    raw = _RawBatch(sim.model, n, steps * dec, nthread)
    times: dict[str, list[float]] = {"ours": [], "batch": []}
    ctrl = np.empty((steps, n, 12))
    for trial in range(trials):
        batch_actions = actions()
        raw.mirror(sim.batch, _PER_ENV_FIELDS)
        start = sim.batch.state.copy()

        @torch.inference_mode()  # as the runner's rollouts call the env
        def ours(batch_actions=batch_actions) -> None:
            for t, a in enumerate(batch_actions):
                env.step(a)
                ctrl[t] = sim.joint_targets

        elapsed, _ = _time(ours)
        times["ours"].append(elapsed)
        control = np.ascontiguousarray(np.repeat(ctrl.transpose(1, 0, 2), dec, axis=1))
        elapsed, _ = raw.run(start, control)
        times["batch"].append(elapsed)
        _progress(f"  trial {trial + 1}/{trials}: task {n * steps / times['ours'][-1]:,.0f}, "
                  f"raw {n * steps / times['batch'][-1]:,.0f} policy steps/s")
    med = {k: statistics.median(v) for k, v in times.items()}
    result = {
        "num_envs": n, "threads": nthread, "terrain": terrain, "trials": trials, "policy_steps_per_trial": steps,
        "task_policy_steps_per_s": n * steps / med["ours"], "raw_policy_steps_per_s": n * steps / med["batch"],
        "ratio": med["batch"] / med["ours"],
    }
    if as_json:
        print(json.dumps(result))
    else:
        print(f"task step   {result['task_policy_steps_per_s']:>10,.0f} policy steps/s")
        print(f"raw MuJoCo  {result['raw_policy_steps_per_s']:>10,.0f} policy steps/s (same model, terrain, threads)")
        print(f"ratio task / raw: {result['ratio']:.3f}")
    return result


def _timed(fn, clock: dict[str, float], key: str, sync):
    """fn, its seconds added to clock[key]; `sync` waits for queued GPU work at both ends, so that a
    section holds its own GPU time."""
    def timed(*args, **kwargs):
        sync()
        start = time.perf_counter()
        out = fn(*args, **kwargs)
        sync()
        clock[key] += time.perf_counter() - start
        return out

    return timed


def bench_train(num_envs: int = 1024, variant: str = "dreamflex", iterations: int = 3, terrain: str = "curriculum",
                experiment: str = "cpu", device: str = "cpu", threads: int = 0, as_json: bool = False,
                overrides: list[str] | None = None) -> dict:
    """Seconds per training iteration (medians) split into simulation (MuJoCo's steps), task (the rest of
    the env step), inference (the policy and the rollout storage), update and copies (the state and the
    joint targets between the simulator's host memory and `device`), and the collection's pace against
    raw MuJoCo replaying its joint targets on the same envs and threads right after it (collection_ratio)."""
    from legged_fault.envs.locomotion_env import FaultLocomotionEnv
    from legged_fault.runners.runner import FaultRunner, collect
    from legged_fault.runners.variants import phases, train_cfg
    from legged_fault.train import load_experiment

    if iterations < 1:
        raise ConfigError(f"iterations must be >= 1, got {iterations}")
    pairs = dict(map(split_pair, overrides or []))
    cfg = load_experiment(experiment, pairs | {"variant": variant, "task.sim.num_envs": num_envs, "device": device,
                                               "task.terrain.preset": terrain, "task.sim.threads": threads})
    check_device(cfg.device)
    nthread = cfg.task.sim.threads = resolve_threads(cfg.task.sim.threads)
    _progress(f"bench train: {variant}, {num_envs} envs, {nthread} threads, {cfg.device}, "
              f"terrain {terrain!r}: building")
    env = FaultLocomotionEnv(cfg.task)
    phase = phases(variant)[0]
    runner = FaultRunner(env, train_cfg(variant, cfg.algorithm, phase, cfg.device), None, cfg.device, variant, phase)
    sim, steps = env.sim, cfg.algorithm.num_steps_per_env
    sync = torch.cuda.synchronize if env.device.type == "cuda" else lambda: None
    clock: dict[str, float] = defaultdict(float)
    replay: list[np.ndarray] = []  # each step's joint targets after the bounds, for raw MuJoCo
    sim_step = _timed(sim.step, clock, "physics", lambda: None)

    def step_and_record(targets: torch.Tensor) -> torch.Tensor:
        unstable = sim_step(targets)
        start = time.perf_counter()
        replay.append(sim.joint_targets.numpy().copy())
        clock["replay"] += time.perf_counter() - start
        return unstable

    # instance attributes shadow the methods: each call of these is timed (and synchronised)
    sim.step = step_and_record
    env._step_sim = _timed(env._step_sim, clock, "host_ward", sync)
    env._sim_state = _timed(env._sim_state, clock, "device_ward", sync)
    runner.alg.act = _timed(runner.alg.act, clock, "act", sync)
    runner.alg.process_env_step = _timed(runner.alg.process_env_step, clock, "store", sync)
    raw = _RawBatch(sim.model, num_envs, steps * sim.decimation, nthread)
    rows: dict[str, list[float]] = defaultdict(list)
    for it in range(iterations + 1):  # the first iteration warms up and is not counted
        raw.mirror(sim.batch, _PER_ENV_FIELDS)
        start_state = sim.batch.state.copy()
        clock.clear()
        replay.clear()
        collect(runner.alg, env, steps, clock)  # adds the env's seconds as clock["simulation"]
        update, _ = _time(lambda: (runner.alg.update(), sync()))
        control = np.ascontiguousarray(np.repeat(np.stack(replay, 1), sim.decimation, axis=1))
        raw_s, _ = raw.run(start_state, control)
        if it:
            split = {"simulation": clock["physics"],
                     "task": clock["simulation"] - clock["host_ward"] - clock["device_ward"],
                     "inference": clock["act"] + clock["store"],
                     "update": update,
                     "copies": clock["host_ward"] - clock["physics"] - clock["replay"] + clock["device_ward"]}
            for key, value in split.items():
                rows[key].append(value)
            rows["collection"].append(sum(split.values()) - update)
            rows["raw_mujoco"].append(raw_s)
            _progress(f"  iteration {it}/{iterations}: " + ", ".join(f"{k} {v:.3f} s" for k, v in split.items())
                      + f"; raw MuJoCo {raw_s:.3f} s")
    precision = "bfloat16" if runner.alg.use_mixed_precision else "float32"
    result = {"variant": variant, "experiment": experiment, "device": str(env.device), "num_envs": num_envs,
              "threads": nthread, "terrain": terrain, "steps_per_iteration": steps, "update_precision": precision,
              **{f"{k}_s": statistics.median(v) for k, v in rows.items()}}
    result["iteration_s"] = sum(result[f"{k}_s"] for k in ("simulation", "task", "inference", "update", "copies"))
    result["env_steps_per_s"] = num_envs * steps / result["iteration_s"]
    result["collection_steps_per_s"] = num_envs * steps / result["collection_s"]
    result["raw_steps_per_s"] = num_envs * steps / result["raw_mujoco_s"]
    result["collection_ratio"] = result["raw_mujoco_s"] / result["collection_s"]
    if as_json:
        print(json.dumps(result))
    else:
        print(f"{variant}, {num_envs} envs, {nthread} threads, {result['device']}: {result['iteration_s']:.2f} s per "
              f"iteration = simulation {result['simulation_s']:.2f} + task {result['task_s']:.2f} + inference "
              f"{result['inference_s']:.2f} + update {result['update_s']:.2f} + copies {result['copies_s']:.3f} "
              f"({result['env_steps_per_s']:,.0f} env steps/s; {precision} update)")
        print(f"collection {result['collection_steps_per_s']:,.0f} policy steps/s, raw MuJoCo "
              f"{result['raw_steps_per_s']:,.0f}: collection_ratio {result['collection_ratio']:.3f}")
    return result


def _latencies_ms(step, steps: int, warmup: int = 50) -> list[float]:
    for _ in range(warmup):
        step()
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        step()
        times.append((time.perf_counter() - start) * 1e3)
    return times


def _jit_step(path: Path, history: np.ndarray):
    from legged_fault.export import torchscript

    with torchscript():
        model = torch.jit.load(str(path))
    x = torch.from_numpy(history)

    def step() -> None:
        with torch.no_grad():
            model(x)

    return step


def _onnx_step(path: Path, history: np.ndarray):
    try:
        import onnxruntime
    except ImportError:
        raise ConfigError("onnxruntime is not installed (pip install onnxruntime): it runs the .onnx file") from None
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    return lambda: session.run(None, {"history": history})


def bench_export(folder: str, steps: int = 1000, as_json: bool = False) -> dict:
    """Per-step latency of the exported policy files in `folder` at batch 1 on one CPU thread."""
    from legged_fault.export import FILES, METADATA

    if steps < 1:
        raise ConfigError(f"steps must be >= 1, got {steps}")
    path = Path(folder)
    found = {fmt: path / name for fmt, name in FILES.items() if (path / name).is_file()}
    if not (path / METADATA).is_file() or not found:
        raise ConfigError(f"{folder!r} holds no exported policy ({METADATA} and {' or '.join(FILES.values())}): "
                          "write one with legged-fault export")
    try:
        size = json.loads((path / METADATA).read_text())["input"]["shape"][1]
    except (ValueError, KeyError, IndexError, TypeError):
        raise ConfigError(f"{path / METADATA} is not the metadata legged-fault export writes") from None
    history = np.random.default_rng(0).standard_normal((1, size)).astype(np.float32)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the robot's computer runs the policy beside everything else
    try:
        result: dict = {"folder": folder, "batch": 1, "threads": 1, "steps": steps, "budget_ms": 20.0}
        for fmt, file in found.items():
            times = _latencies_ms((_jit_step if fmt == "jit" else _onnx_step)(file, history), steps)
            result[fmt] = {"file": str(file), "median_ms": statistics.median(times),
                           "p99_ms": float(np.percentile(times, 99))}
    finally:
        torch.set_num_threads(threads)
    if as_json:
        print(json.dumps(result))
    else:
        for fmt in found:
            print(f"{fmt:5s} {result[fmt]['median_ms']:.3f} ms median, {result[fmt]['p99_ms']:.3f} ms p99 per step "
                  f"(batch 1, 1 thread; the paper's 50 Hz budget: 20 ms)")
    return result
