# The paper's comparison (Fig. 5, Table III) at a CPU budget: every variant, three seeds.
# `legged-fault sweep experiments/ablation.yaml`; the summary lands in runs/ablation/summary.md.
max_iterations: 300
algorithm:
  mixed_precision: auto  # as in experiments/cpu.yaml
task:
  sim:
    num_envs: 1024
  terrain:
    preset: curriculum
sweep:
  variants: [dreamflex, no_fault_vector, no_modulation, oracle, ftnet, kim]
  seeds: [0, 1, 2]
  out: runs/ablation
