site_name: legged_fault
site_description: Fault-tolerant Go1 locomotion on MuJoCo and rsl-rl, a reproduction of DreamFLEX
docs_dir: docs
# the lab notebook's committed run folders (checkpoints, logs, eval JSON): the record, not pages
exclude_docs: |
  lab_notebook/runs/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - toc:
      permalink: true
# --strict turns every warning into an error: broken pages, links and anchors fail the build
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting_started.md
  - Architecture: architecture.md
  - The task against the paper: task.md
  - Terrains: terrain.md
  - Training: training.md
  - Configuration:
      - Experiments and overrides: configuration.md
      - Reference: configuration_reference.md
  - Extending: extending.md
  - The simulator: simulator.md
  - Evaluation: evaluation.md
  - Deployment: deployment.md
  - "Scale: cores, GPUs, machines": scale.md
  - The Go1 model: go1.md
  - Lab notebook:
      - lab_notebook/index.md
      - Training on a CPU: lab_notebook/training_on_a_cpu.md
      - Table III on the CPU runs: lab_notebook/table_iii.md
      - Throughput of training: lab_notebook/throughput.md
      - What was tried on 2 cores: lab_notebook/cpu_runs.md
      - "Limp motors: walking on three legs": lab_notebook/limp_motors.md
      - The ablations: lab_notebook/ablations.md
