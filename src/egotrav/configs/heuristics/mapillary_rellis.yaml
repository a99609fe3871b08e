# The paper's Mask2Former + heuristic baseline on Rellis-3D (its Section IV-D footnote): field settings.
# Classes not listed are 0.
1.0: [Terrain]
