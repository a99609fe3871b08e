# Mapillary Vistas class names (as in the Mask2Former Mapillary checkpoints' id2label) -> label-rule roles.
crosswalk: ["Lane Marking - Crosswalk", "Crosswalk - Plain"]
road: ["Road", "Lane Marking - General", "Service Lane", "Bike Lane"]
vegetation: ["Vegetation"]
