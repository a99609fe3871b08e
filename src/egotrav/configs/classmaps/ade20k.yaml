# ADE20K (150 classes, as in the Segformer and Mask2Former ADE checkpoints) -> label-rule roles.
crosswalk: []
road: ["road"]
vegetation: ["tree", "plant", "palm"]
