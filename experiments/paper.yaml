# The paper's configuration (DreamFLEX, section III-A): 4096 envs, PPO of Table II, the full
# curriculum terrain with fractal noise, faults on half of the envs with the failure curriculum.
variant: dreamflex
max_iterations: 2000
log_dir: runs/dreamflex_paper
task:
  sim:
    num_envs: 4096
  terrain:
    preset: curriculum
