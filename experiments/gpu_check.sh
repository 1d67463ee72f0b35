#!/usr/bin/env bash
# The GPU path end to end on one machine (docs/scale.md, "The device check"): the unit tests that need
# CUDA, `bench sim` on every core, `bench train` with the learner on the GPU, 20 iterations of the paper
# experiment and a 1-process torchrun on NCCL. Each step's status, seconds and key numbers go to
# OUT_DIR/gpu_check.json (its output to OUT_DIR/<step>.out and .log); the exit status is non-zero if one
# failed.
#
#   bash experiments/gpu_check.sh OUT_DIR            one GPU and 16 cores: under 8 minutes
#   bash experiments/gpu_check.sh --dry-run OUT_DIR  the same steps on the CPU at small sizes (gloo)
#   bash experiments/gpu_check.sh --download-wheels  with network: what torch does not bring, into wheels/
#
# The machine needs Python and torch only: a package that does not import is installed into that
# Python from wheels/ (WHEELS=DIR elsewhere), without network, and then the checkout itself (editable).
# PYTHON (default python3), THREADS (default 16; the dry run: every core, at most 16) and CHECK_DEVICE
# (default cuda) change the rest.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-python3}
WHEELS=${WHEELS:-$ROOT/wheels}

# module to import: the distributions that provide it (pinned where the project is tested at that version)
REQUIREMENTS=(
  "numpy:numpy"
  "mujoco:mujoco-core==4.2.0"
  "tensordict:tensordict==0.15.7 cloudpickle pyvers"
  "rsl_rl:rsl-rl-lib==5.5.1"
  "yaml:pyyaml"
  "tensorboard:tensorboard absl-py protobuf"
  "git:GitPython gitdb smmap"
  "trimesh:trimesh"
  "pytest:pytest iniconfig pluggy packaging pygments"
)

if [ "${1:-}" = "--download-wheels" ]; then
  dists=()
  for req in "${REQUIREMENTS[@]}"; do read -ra more <<< "${req#*:}"; dists+=("${more[@]}"); done
  exec "$PY" -m pip download --no-deps --only-binary=:all: --python-version 3.12 --platform manylinux_2_28_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 -d "$WHEELS" "${dists[@]}"
fi
dry=0
if [ "${1:-}" = "--dry-run" ]; then dry=1; shift; fi
if [ $# -ne 1 ] || [[ $1 == -* ]]; then
  echo "usage: bash experiments/gpu_check.sh [--dry-run] OUT_DIR | --download-wheels" >&2
  exit 2
fi
mkdir -p "$1" && OUT=$(cd "$1" && pwd) || exit 2
rm -rf "$OUT/train" "$OUT/torchrun" "$OUT/steps.tsv"
cd "$ROOT" || exit 2

if ((dry)); then
  THREADS=${THREADS:-$(( $(nproc) < 16 ? $(nproc) : 16 ))}
  DEVICE=cpu BACKEND=gloo ENVS=128 TRAIN_ENVS=64 ITERATIONS=2 BENCH_ITERATIONS=2 TRIALS=3 STEPS=10
  SHORT=(--set algorithm.num_steps_per_env=8)  # the collection of an iteration, a third as long
  # one torch thread: on a small CPU that also runs the simulator (and other jobs), torch's thread
  # barriers stall the update's many small operations (22 s instead of 0.4 s on 2 busy cores)
  export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
  LIMIT=(240 120 180 180 180)
else
  THREADS=${THREADS:-16}
  DEVICE=${CHECK_DEVICE:-cuda} BACKEND=nccl ENVS=4096 TRAIN_ENVS=4096 ITERATIONS=20 BENCH_ITERATIONS=3 TRIALS=5 STEPS=25
  SHORT=()
  # s per step after the setup, 7.5 minutes in all; the steps should take about 4 (not yet run on a GPU)
  LIMIT=(100 60 100 130 60)
fi

failed=0
step() {  # step NAME LIMIT_S COMMAND...: stdout to NAME.out, stderr to NAME.log, a line in steps.tsv (0 s: no limit)
  local name=$1 limit=$2 start rc
  shift 2
  echo "== $name: $*" >&2
  start=$(date +%s%N)
  if [ "$limit" -gt 0 ]; then timeout "$limit" "$@"; else "$@"; fi > "$OUT/$name.out" 2> "$OUT/$name.log"
  rc=$?
  printf '%s\t%s\t%s\t%s\n' "$name" "$rc" "$(( ($(date +%s%N) - start) / 1000000 ))" "$*" >> "$OUT/steps.tsv"
  if [ "$rc" -ne 0 ]; then failed=1; echo "== $name failed (exit $rc):" >&2; tail -n 20 "$OUT/$name.log" >&2; fi
}

install_missing() {  # each requirement whose module does not import, from the wheels; then the checkout
  local missing=() modules=() req
  for req in "${REQUIREMENTS[@]}"; do
    modules+=("${req%%:*}")
    if ! "$PY" -c "import ${req%%:*}" 2>/dev/null; then read -ra more <<< "${req#*:}"; missing+=("${more[@]}"); fi
  done
  if [ ${#missing[@]} -gt 0 ]; then
    "$PY" -m pip install -q --no-index --no-deps --find-links "$WHEELS" "${missing[@]}" || return
  fi
  if ! "$PY" -c "import legged_fault" 2>/dev/null; then  # the package finds resources/ through its install
    "$PY" -m pip install -q --no-index --no-deps --no-build-isolation -e "$ROOT" || return
    missing+=("legged_fault (editable)")
  fi
  "$PY" -c "import legged_fault, $(IFS=,; echo "${modules[*]}")" &&
    echo "installed: ${missing[*]:-nothing (every package imports)}"
}

cat > "$OUT/torchrun_check.py" <<'EOF'
"""Under torchrun: one all_reduce on the backend, then `legged-fault train` with the given arguments."""
import json
import os
import sys

import torch
import torch.distributed as dist

from legged_fault.cli import main

backend = sys.argv[1]
dist.init_process_group(backend)
device = torch.device("cuda", int(os.environ["LOCAL_RANK"])) if backend == "nccl" else torch.device("cpu")
x = torch.full((4,), float(dist.get_rank() + 1), device=device)
dist.all_reduce(x)
ok = bool((x == sum(range(1, dist.get_world_size() + 1))).all())
print(json.dumps({"backend": backend, "world_size": dist.get_world_size(), "all_reduce_ok": ok}), flush=True)
rc = main(["train", *sys.argv[2:]])
dist.destroy_process_group()
sys.exit(rc or not ok)
EOF

started=$(date +%s)
step setup 0 install_missing
step unit_tests "${LIMIT[0]}" "$PY" -m pytest -q -p no:cacheprovider tests/test_device.py
step bench_sim "${LIMIT[1]}" "$PY" -m legged_fault.cli bench sim --num-envs "$ENVS" --threads "$THREADS" \
  --terrain curriculum --trials "$TRIALS" --steps "$STEPS" --json
step bench_train "${LIMIT[2]}" "$PY" -m legged_fault.cli bench train --experiment paper --device "$DEVICE" \
  --num-envs "$ENVS" --threads "$THREADS" --iterations "$BENCH_ITERATIONS" --json "${SHORT[@]}"
step train "${LIMIT[3]}" "$PY" -m legged_fault.cli train --experiment paper --device "$DEVICE" \
  --num-envs "$TRAIN_ENVS" --threads "$THREADS" --max-iterations "$ITERATIONS" --log-dir "$OUT/train" "${SHORT[@]}"
step torchrun "${LIMIT[4]}" "$PY" -m torch.distributed.run --standalone --nproc_per_node=1 "$OUT/torchrun_check.py" \
  "$BACKEND" --experiment paper --device "$DEVICE" --num-envs "$TRAIN_ENVS" --threads "$THREADS" \
  --max-iterations 2 --log-dir "$OUT/torchrun" "${SHORT[@]}"

"$PY" - "$OUT" "$dry" "$(( $(date +%s) - started ))" <<'EOF'
"""OUT/gpu_check.json from steps.tsv and each step's output."""
import json
import os
import platform
import re
import statistics
import sys
from pathlib import Path

out, dry, total = Path(sys.argv[1]), sys.argv[2] == "1", int(sys.argv[3])


def last_json(name):
    """The last line of a step's stdout that is a JSON object (the --json output)."""
    lines = (out / f"{name}.out").read_text().splitlines() if (out / f"{name}.out").is_file() else []
    for line in reversed(lines):
        if line.startswith("{"):
            return json.loads(line)
    return {}


def run_numbers(folder):
    """A run folder's iterations and medians of its tensorboard timing (the first iteration left out)."""
    from legged_fault.tb_logs import read_scalars

    scalars = read_scalars(folder)
    steps, fps = scalars["Perf/total_fps"]
    median = lambda tag: statistics.median(scalars[tag][1][1:] or scalars[tag][1])  # noqa: E731
    return {"iterations": len(steps), "env_steps_per_s": median("Perf/total_fps"),
            "collection_s": median("Perf/collection_time"), "learning_s": median("Perf/learning_time"),
            "checkpoints": sorted(p.name for p in Path(folder).glob("model_*.pt"))}


numbers = {
    "setup": lambda: {"installed": (out / "setup.out").read_text().strip().splitlines()[-1]},
    "unit_tests": lambda: {"summary": re.findall(r"\d+ (?:passed|failed|skipped|errors?)",
                                                 (out / "unit_tests.out").read_text().splitlines()[-1])},
    "bench_sim": lambda: last_json("bench_sim"),
    "bench_train": lambda: last_json("bench_train"),
    "train": lambda: run_numbers(out / "train"),
    "torchrun": lambda: last_json("torchrun") | run_numbers(out / "torchrun"),
}
steps = []
for line in (out / "steps.tsv").read_text().splitlines():
    name, rc, ms, command = line.split("\t")
    entry = {"name": name, "status": "passed" if rc == "0" else "failed", "exit_code": int(rc),
             "seconds": round(int(ms) / 1000, 1), "command": command, "log": f"{name}.log"}
    try:
        entry["numbers"] = numbers[name]()
    except Exception as exc:  # a failed step leaves no numbers to read; its log says why
        entry["numbers"] = {"unread": f"{type(exc).__name__}: {exc}"}
    steps.append(entry)
cpuinfo = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").is_file() else ""
machine = {"python": platform.python_version(), "cpu_cores": os.cpu_count(),
           "cpu": next(iter(re.findall(r"model name\s*: (.*)", cpuinfo)), platform.processor())}
try:
    import mujoco
    import torch

    machine |= {"torch": torch.__version__, "mujoco": mujoco.__version__, "cuda": torch.version.cuda,
                "gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None}
except ImportError as exc:
    machine["import_error"] = str(exc)
result = {"mode": "dry-run (CPU, small sizes)" if dry else "GPU", "passed": all(s["status"] == "passed" for s in steps),
          "total_seconds": total, "machine": machine, "steps": steps}
(out / "gpu_check.json").write_text(json.dumps(result, indent=2) + "\n")
print(f"{out / 'gpu_check.json'}: " + ", ".join(f"{s['name']} {s['status']} {s['seconds']} s" for s in steps))
EOF
exit "$failed"
