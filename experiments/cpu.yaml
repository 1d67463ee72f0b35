# The CPU-sized DreamFLEX experiment: what `legged-fault train` runs with no arguments.
# 1024 envs on the curriculum terrain, sized for a 2-core laptop (README: "Training on a CPU").
variant: dreamflex
max_iterations: 700
log_dir: runs/dreamflex_cpu
task:
  sim:
    num_envs: 1024
  terrain:
    preset: curriculum
