# CamVid class indices (SegNet tutorial copy): 0 sky, 1 building, 2 pole, 3 road, 4 pavement, 5 tree,
# 6 sign, 7 fence, 8 car, 9 pedestrian, 10 bicyclist, 11 unlabelled. A pedestrian robot walks on pavement.
traversable: [4]
ignore: [11]
