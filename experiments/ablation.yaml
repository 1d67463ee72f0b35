# The paper's comparison (Fig. 5, Table III) on the default recipe: every variant, three seeds, each
# trained as `legged-fault train` trains the default (experiments/cpu.yaml: 1024 envs, 850 iterations,
# its terrain; kim's teacher and student 850 each), then measured with the Table III protocol.
# `legged-fault sweep experiments/ablation.yaml` trains into runs/ablation/<variant>/seed_<k> and writes
# runs/ablation/summary.md; `legged-fault report runs/ablation --out results` the results folder.
# A run of the default already trained on a seed is copied in (runs/dreamflex_cpu ->
# runs/ablation/dreamflex/seed_0) and reused, not trained again.
extends: cpu
sweep:
  variants: [dreamflex, no_fault_vector, no_modulation, oracle, ftnet, kim]
  seeds: [0, 1, 2]
  out: runs/ablation
