# The paper's field profile (its RELLIS-3D runs): a longer horizon over slower, wider terrain.
name: field
footsteps:
  horizon: 4.5
  prompts: 3
  min_depth: 0.3
refine:
  add_roles: []
  remove_roles: [vegetation]   # the paper's RELLIS-3D change: SAM over-grows into grass and bushes
