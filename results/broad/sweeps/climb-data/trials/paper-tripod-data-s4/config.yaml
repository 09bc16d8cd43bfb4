name: paper-tripod-data-s4
seed: 4
designs:
- train
terrains:
- stairs
- curbs
designs_per_iteration: null
terrain_draw: fixed
iterations: 40
workers: 2
torch_threads: 2
init_checkpoint: null
init_curriculum: false
model_steps_first: 1000
policy_steps: 60
sim:
  control_dt: 0.08333333333333333
  substeps: 5
  solver_iterations: 50
  spawn_clearance: 0.03
  settle_time: 0.5
  perturb_xy: 0.05
  perturb_yaw: 0.1
  perturb_joints: 0.1
  flip_up_z: 0.3
noise:
  orientation: 0.01
  angular_velocity: 0.05
  joint_angle: 0.005
  joint_velocity: 0.05
  heightmap: 0.01
data:
  initial_episodes: 24
  initial_steps: 100
  spline_scale: 0.6
  policy_episodes: 4
  noisy_episodes: 4
  tripod_episodes: 2
  policy_steps: 100
  action_noise: 0.3
  start_states_per_design: 512
  face_forward: true
  max_transitions: 1500000
  start_yaw_spread: 0.35
curriculum:
  step_cm: 2.0
  max_cm: 14.0
  threshold_m: 2.0
  allowed_lagging: 1
model:
  steps: 300
  batch_size: 512
  lr: 0.001
  weight_decay: 0.0
  grad_clip: 10.0
  val_fraction: 0.1
  eval_every: 100
  max_val_windows: 2048
  keep_best: true
  refit_normalizers: true
  seed: 4
  mirror_data: true
dynamics:
  gnn:
    hidden: 64
    encoder_layers: 1
    update_layers: 2
    decoder_layers: 2
    combine: sum
    message: 32
    update: mlp
    aggregation: sum
    port_aware: true
    activation: silu
    heightmap: true
    cnn_channels:
    - 8
    - 16
    heightmap_clip: 1.0
    out_init_scale: 0.1
  input_min_std: 0.01
  output_min_std: 1.0e-05
  loss_weights:
    body: 1.0
    leg: 1.0
    wheel: 1.0
policy:
  gnn:
    hidden: 32
    encoder_layers: 1
    update_layers: 2
    decoder_layers: 2
    combine: sum
    message: 32
    update: gru
    aggregation: sum
    port_aware: true
    activation: silu
    heightmap: true
    cnn_channels:
    - 8
    - 16
    heightmap_clip: 1.0
    out_init_scale: 0.1
  init_std: 0.3
  min_std: 0.02
  max_std: 1.0
  mirror: true
policy_opt:
  batch_size: 192
  horizon: 12
  lr: 0.003
  lr_decay: 0.5
  min_lr: 1.0e-06
  grad_clip: 1.0
  entropy_coef: 0.001
  imagined_fraction: 0.5
  validate_every: 20
  validation_multiplier: 4
  validation_tolerance: 0.02
  obs_noise: 0.0
  detach_heightmap_pose: false
  max_nonfinite: 5
  seed: 4
reward:
  forward: 1.0
  roll: 0.05
  pitch: 0.05
  yaw: 0.05
  lateral: 0.01
  effort: 0.001
  stance: 0.2
eval_episodes: 4
eval_steps: 200
select_top: 8
select_episodes: 10
select_design_draw: null
select_height_cm:
- 2.0
- 10.0
