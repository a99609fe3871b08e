# The paper's urban profile. Every field is documented in egotrav.config (see docs/).
name: urban
footsteps:
  horizon: 3.0      # T': seconds of future trajectory projected into each keyframe
  prompts: 3        # n_p: footsteps kept as prompts by farthest point sampling
  min_depth: 0.3    # metres in front of the camera below which a footstep is dropped
refine:
  add_roles: [crosswalk]
  remove_roles: [road]
  footsteps_inside_fraction: 0.5
  removed_value: 0.25
