# Synthetic example room made by maps/make_example.py. DO NOT EDIT: run python maps/make_example.py
image: example_room.pgm
mode: trinary
resolution: 0.05
origin: [-1.358, -3.109, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
