# The paper's Segformer + heuristic baseline on Rellis-3D (its Section IV-D footnote): field settings.
# Classes not listed are 0.
1.0: [path, grass, sand, dirt track, land, field]
0.5: [hill, earth]
