variant: ftnet
max_iterations: 1700
seed: 0
log_dir: runs/ablation/ftnet/seed_0
device: cpu
task:
  device: cpu
  seed: 0
  episode_length: 20.0
  action_scale: 0.25
  action_clip: 10.0
  action_latency: false
  base_height_target: 0.283
  standing_foot_z: -0.26
  spawn_xy_noise: 0.5
  max_init_level: 0
  auto_reset: true
  sim:
    backend: mujoco_cpu
    num_envs: 1024
    threads: 0
    decimation: 4
    timestep: 0.005
    torque_speed_envelope: false
    max_speed: 100.0
    robot:
      model_path: /work/main/resources/robots/go1/go1.xml
      default_joint_pos:
      - 0.1
      - 0.8
      - -1.5
      - -0.1
      - 0.8
      - -1.5
      - 0.1
      - 1.0
      - -1.5
      - -0.1
      - 1.0
      - -1.5
      spawn_height: 0.34
      kp: 28.5
      kd: 0.72
      torque_limits:
      - 23.7
      - 23.7
      - 35.55
      - 23.7
      - 23.7
      - 35.55
      - 23.7
      - 23.7
      - 35.55
      - 23.7
      - 23.7
      - 35.55
      velocity_limits:
      - 30.1
      - 30.1
      - 20.06
      - 30.1
      - 30.1
      - 20.06
      - 30.1
      - 30.1
      - 20.06
      - 30.1
      - 30.1
      - 20.06
      armature: 0.01
      damping: 0.0
      frictionloss: 0.0
    contact:
      cone: pyramidal
      impratio: 1.0
      condim: 3
    randomization:
      foot_friction:
      - 0.2
      - 1.25
      added_trunk_mass:
      - -1.0
      - 2.0
      trunk_com_offset:
      - -0.02
      - 0.02
      motor_strength:
      - 0.9
      - 1.1
      kp_factor:
      - 0.9
      - 1.1
      kd_factor:
      - 0.9
      - 1.1
  terrain:
    preset: curriculum
    tile_size: 8.0
    horizontal_scale: 0.05
    num_levels: 10
    num_columns: 20
    proportions:
    - 0.3
    - 0.4
    - 0.0
    - 0.0
    - 0.3
    border: 25.0
    platform_size: 2.0
    seed: 0
    kinds:
      smooth:
        max_slope: 0.4
      rough:
        max_slope: 0.4
        noise: 0.05
        noise_step: 0.2
        blend: 0.3
      discrete:
        min_height: 0.03
        height_gain: 0.12
        size:
        - 1.0
        - 2.0
        count: 20
      stairs:
        min_riser: 0.05
        riser_gain: 0.13
        tread: 0.3
      fractal:
        amplitude:
        - 0.04
        - 0.12
        octaves: 4
        lacunarity: 2.0
        gain: 0.4
        wavelength: 2.0
        blend: 0.5
  commands:
    lin_vel_x:
    - -1.0
    - 1.0
    lin_vel_y:
    - -1.0
    - 1.0
    yaw_rate:
    - -1.0
    - 1.0
    resample_time: 10.0
    min_lin_speed: 0.2
    forward_share: 0.5
  observations:
    history_length: 50
    noise: true
    noise_level: 1.0
    scan_x:
    - -0.8
    - 0.8
    - 17
    scan_y:
    - -0.5
    - 0.5
    - 11
    policy:
      base_ang_vel:
        func: legged_fault.envs.observations:base_ang_vel
        scale: 0.25
        noise: 0.2
        clip: null
        mirror: legged_fault.envs.symmetry:axial
      projected_gravity:
        func: legged_fault.envs.observations:projected_gravity
        scale: 1.0
        noise: 0.05
        clip: null
        mirror: legged_fault.envs.symmetry:vector
      command:
        func: legged_fault.envs.observations:velocity_command
        scale:
        - 2.0
        - 2.0
        - 0.25
        noise: 0.0
        clip: null
        mirror: legged_fault.envs.symmetry:command
      joint_pos:
        func: legged_fault.envs.observations:joint_pos_rel
        scale: 1.0
        noise: 0.01
        clip: null
        mirror: legged_fault.envs.symmetry:joints
      joint_vel:
        func: legged_fault.envs.observations:joint_vel
        scale: 0.05
        noise: 1.5
        clip: null
        mirror: legged_fault.envs.symmetry:joints
      last_action:
        func: legged_fault.envs.observations:last_action
        scale: 1.0
        noise: 0.0
        clip: null
        mirror: legged_fault.envs.symmetry:joints
    privileged:
      base_lin_vel:
        func: legged_fault.envs.observations:base_lin_vel
        scale: 2.0
        noise: 0.0
        clip: null
        mirror: legged_fault.envs.symmetry:vector
      fault:
        func: legged_fault.envs.observations:fault_vector
        scale: 1.0
        noise: 0.0
        clip: null
        mirror: legged_fault.envs.symmetry:legs
      push_force:
        func: legged_fault.envs.observations:push_force
        scale: 0.01
        noise: 0.0
        clip: null
        mirror: legged_fault.envs.symmetry:vector
      height_scan:
        func: legged_fault.envs.observations:height_scan
        scale: 5.0
        noise: 0.0
        clip: 1.0
        mirror: legged_fault.envs.symmetry:scan
  rewards:
    terms:
      track_lin_vel:
        func: legged_fault.envs.rewards:track_lin_vel
        weight: 1.0
        params:
          sigma: 0.25
      track_yaw_rate:
        func: legged_fault.envs.rewards:track_yaw_rate
        weight: 0.5
        params:
          sigma: 0.25
      lin_vel_z:
        func: legged_fault.envs.rewards:lin_vel_z
        weight: -2.0
        params: {}
      ang_vel_xy:
        func: legged_fault.envs.rewards:ang_vel_xy
        weight: -0.05
        params: {}
      orientation:
        func: legged_fault.envs.rewards:orientation
        weight: -0.2
        params: {}
      joint_acc:
        func: legged_fault.envs.rewards:joint_acc
        weight: -2.5e-07
        params: {}
      joint_power:
        func: legged_fault.envs.rewards:joint_power
        weight: -2.0e-05
        params: {}
      base_height:
        func: legged_fault.envs.rewards:base_height
        weight: -1.0
        params: {}
      action_rate:
        func: legged_fault.envs.rewards:action_rate
        weight: -0.01
        params: {}
      smoothness:
        func: legged_fault.envs.rewards:smoothness
        weight: -0.01
        params: {}
      power_distribution:
        func: legged_fault.envs.rewards:power_distribution
        weight: -1.0e-06
        params: {}
      feet_air_time:
        func: legged_fault.envs.rewards:feet_air_time
        weight: 1.5
        params:
          target: 0.3
          min_command: 0.1
      foot_clearance:
        func: legged_fault.envs.rewards:foot_clearance
        weight: -0.5
        params:
          height: 0.08
      raibert:
        func: legged_fault.envs.rewards:raibert
        weight: -1.0e-05
        params:
          gait_period: 0.6
      faulty_leg_joint_motion:
        func: legged_fault.envs.rewards:faulty_leg_joint_motion
        weight: -0.2
        params: {}
      faulty_leg_contact:
        func: legged_fault.envs.rewards:faulty_leg_contact
        weight: -0.1
        params:
          threshold: 1.0
      knee_collision:
        func: legged_fault.envs.rewards:knee_collision
        weight: 0.0
        params:
          threshold: 0.1
  faults:
    fault_probability: 0.5
    locked_probability: 0.3
    lock_threshold: 0.05
    max_faulty_joints: 1
    onset:
    - 0.0
    - 0.0
    curriculum: true
    delta_q: 0.05
    delta_k: 0.0125
    k_max: 0.25
    reward_threshold: 0.6
    update_interval: 24
    full_k_range_share: 0.5
    joint_weights:
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
    - 1.0
  pushes:
    enabled: true
    max_force: 60.0
    duration: 0.2
    interval:
    - 4.0
    - 8.0
  terminations:
    contact_force: 1.0
    max_tilt: 1.0
    knee_contact: true
algorithm:
  num_steps_per_env: 24
  save_interval: 50
  mirror_augmentation: true
  mixed_precision: 'off'
  kickstart:
    teacher: ''
    joints: ''
    mirror: true
    weight: 1.0
    anneal_iterations: 0
  ppo:
    clip_param: 0.2
    gamma: 0.99
    lam: 0.95
    num_mini_batches: 4
    learning_rate: 0.001
    num_learning_epochs: 5
    entropy_coef: 0.01
    value_loss_coef: 1.0
    max_grad_norm: 1.0
    desired_kl: 0.01
    schedule: adaptive
  estimator:
    latent_dim: 16
    encoder_dims:
    - 128
    - 64
    decoder_dims:
    - 64
    - 128
    modulation_dims:
    - 64
    kl_weight: 0.1
    learning_rate: 0.001
  model:
    actor_hidden_dims:
    - 512
    - 256
    - 128
    critic_hidden_dims:
    - 256
    - 128
    - 64
    activation: elu
    init_noise_std: 1.0
    obs_normalization: true
stages: []
