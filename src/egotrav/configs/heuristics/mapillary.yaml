# The paper's Mask2Former + heuristic baseline (its Table I footnote): traversability per Mapillary class.
# Classes not listed are 0.
1.0: [Pedestrian Area, Sidewalk, Lane Marking - Crosswalk]
0.5: [Sand, Snow, Terrain]
0.25: [Road, Lane Marking - General]
