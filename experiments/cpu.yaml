# The CPU-sized DreamFLEX experiment: what `legged-fault train` runs with no arguments.
# 1024 envs, sized for a 2-core laptop (docs/lab_notebook/training_on_a_cpu.md): about two hours on
# a 2-core Zen 5 with bfloat16, an estimated 3.6-5.4 on a float32-only one. The time goes to the
# ground its bar is measured on: smooth slopes, rough ground and fractal noise (no stairs or
# discrete blocks; experiments/paper.yaml trains on all five kinds).
variant: dreamflex
# 1700 iterations, so that the failure curriculum reaches limp motors (k = 0, near iteration 1400)
# and trains on them: Table III's limp mean 0.408 at 850 -> 0.206 at 1700 on two seeds, the locked
# one 0.122 -> 0.125 (docs/lab_notebook/limp_motors.md, step (c3)). `--max-iterations 850` halves
# the time for (c2)'s table.
max_iterations: 1700
log_dir: runs/dreamflex_cpu
algorithm:
  # bfloat16 updates where the CPU multiplies it natively, AMX or AVX512-BF16 (1.2-1.4x faster
  # iterations, the same learning curve: docs/training.md, "Mixed precision"); float32 elsewhere
  mixed_precision: auto
  # every minibatch with its left-right mirror image, so that a limp left motor teaches the right
  # one: Table III's limp mean 0.547 -> 0.408 on two seeds, at 1.7-2.0x the time per iteration
  # (docs/lab_notebook/limp_motors.md, step (c2))
  mirror_augmentation: true
  model:
    # the critic at half the actor's width (the paper sizes only the actor): the update's largest
    # network, so 1.3x cheaper iterations, learning per iteration as the 512-256-128 critic does
    # (docs/lab_notebook/training_on_a_cpu.md)
    critic_hidden_dims: [256, 128, 64]
task:
  sim:
    num_envs: 1024
  commands:
    # half the commands straight ahead, vx ~ U(0, 1), the rest from the box [-1, 1]^3 (docs/task.md,
    # "Commands"): the whole bar at 850 iterations on three seeds of four (at 700 on two), the box
    # alone on none of four at 700
    forward_share: 0.5
  faults:
    # more weakened motors, and half the envs drawing k_tau ~ U(0, 0.25) from the start, so that
    # limp motors are trained on before the failure curriculum reaches k = 0 (limp survival 0.475 ->
    # 0.52, limp mean 0.576 -> 0.547, the locked one unchanged: docs/lab_notebook/limp_motors.md, step (c1))
    locked_probability: 0.3
    full_k_range_share: 0.5
  terrain:
    preset: curriculum
    # column shares in the order smooth, rough, discrete, stairs, fractal
    proportions: [0.3, 0.4, 0.0, 0.0, 0.3]
