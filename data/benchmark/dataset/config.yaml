name: urban
footsteps:
  height: 1.6412388388316639
  horizon: 3.0
  prompts: 3
  min_depth: 0.3
  up: null
poses:
  keyframes_per_second: 5.0
  min_parallax_px: 1.0
  camera_model: RADIAL_FISHEYE
  focal_prior: 0.44
  sequential_overlap: 10
  init_min_tri_angle: 4.0
  min_model_size: 5
  mapping_attempts: 3
  max_gravity_spread_deg: 5.0
  ground_image_fraction: 0.4
  ground_inlier_fraction: 0.02
  scale_tolerance: 0.15
prompt:
  model: classical
  batch_size: 4
  working_width: 424
  seed_radius: 0.012
  grabcut_iterations: 5
  corridor_width_m: 1.2
  flood_tolerance: 8
  min_area_fraction: 0.02
  fill_holes: true
refine:
  semantic_model: none
  class_map: auto
  add_roles:
  - crosswalk
  remove_roles:
  - road
  footsteps_inside_fraction: 0.5
  removed_value: 0.25
train:
  init: scratch
  adaptor: conv1x1
  backbone: segformer
  freeze_backbone: false
  epochs: 100
  batch_size: 48
  lr: 1.0e-05
  micro_batch_size: null
  image_size: 512
  val_fraction: 0.1
  seed: 0
  loss: bce
  zero_weight: 0.05
  augment: true
  dropout: true
  rotation_deg: 10.0
  crop_scale:
  - 0.5
  - 1.0
  time_budget_s: null
map:
  size: 10.0
  resolution: 0.025
  min_depth: 0.3
  max_depth: 40.0
  footprint_radius: 0.3
  max_slope_deg: 30.0
  max_step: 0.2
  max_roughness: 0.05
  unobserved_geometric: 0.5
  unobserved_semantic: 0.5
plan:
  w_length: 1.0
  w_geometric: 2.0
  w_semantic: 4.0
  geometric_limit: 0.2
  ahead: 4.0
  time_budget_s: 0.5
  planner_range: null
  seed: 1
