# The paper's Segformer + heuristic baseline (its Table I footnote): traversability per ADE20K class.
# Classes not listed are 0.
1.0: [sidewalk, path, floor]
0.5: [grass, sand, hill, dirt track, land, earth, field]
0.25: [road]
