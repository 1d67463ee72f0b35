# The CPU experiment with a teacher of the locked calves (docs/lab_notebook/training_on_a_cpu.md): a specialist
# of the locked front-left calf (that lock in every episode), trained on with all four calves in
# the draw, then the generalist, kickstarted by it on the samples of a locked left calf and,
# through the mirror, a right one. 650 + 350 iterations, each stage in a folder of the run's own.
extends: cpu
max_iterations: 350
stages:
  - folder: calf_teacher
    max_iterations: 450
    set:
      task.faults.joint_weights: [0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0]
      task.faults.locked_probability: 1.0
  - folder: calf_teacher
    max_iterations: 650
    set:
      task.faults.joint_weights: [0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1]
task:
  commands:
    forward_share: 0.0  # every command from the box, as the recipe was measured (docs/lab_notebook)
algorithm:
  model:
    critic_hidden_dims: [512, 256, 128]  # the paper-size critic, as the recipe was measured (docs/lab_notebook)
  kickstart:
    teacher: "{log_dir}/calf_teacher/model_649.pt"
    joints: FL_calf,RL_calf
