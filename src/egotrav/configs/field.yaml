# The paper's field profile (its RELLIS-3D runs): a longer horizon over slower, wider terrain.
name: field
footsteps:
  horizon: 4.5
  prompts: 3
  min_depth: 0.3
