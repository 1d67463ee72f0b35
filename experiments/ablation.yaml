# The paper's comparison (Fig. 5, Table III) on the default recipe: every variant, each
# trained as `legged-fault train` trains the default (experiments/cpu.yaml: 1024 envs, 1700 iterations,
# its terrain; kim's teacher and student 1700 each), then measured with the Table III protocol.
# `legged-fault sweep experiments/ablation.yaml` trains into runs/ablation/<variant>/seed_<k> and writes
# runs/ablation/summary.md; `legged-fault report runs/ablation --out results` the results folder.
# A run of the default already trained on a seed with the same settings is copied in
# (runs/dreamflex_cpu -> runs/ablation/dreamflex/seed_0) and reused, not trained again.
extends: cpu
algorithm:
  # float32 updates on every CPU, so that no variant's table depends on the machine's bfloat16
  # (the default's `auto`), and the float32 runs of the limp-motor study are this sweep's dreamflex
  # seeds 0 and 1 (docs/lab_notebook/ablations.md)
  mixed_precision: 'off'
sweep:
  variants: [dreamflex, no_fault_vector, no_modulation, oracle, ftnet, kim]
  seeds: [0, 1, 2]
  # the baselines on seed 0 alone (kim trains twice, teacher and student), the ablations on three;
  # list more seeds here to add them
  seeds_by_variant: {oracle: [0], ftnet: [0], kim: [0]}
  out: runs/ablation
