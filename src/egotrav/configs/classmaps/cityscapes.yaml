# Cityscapes class names -> label-rule roles. Cityscapes has no crosswalk class.
crosswalk: []
road: ["road"]
vegetation: ["vegetation"]
