# Synthetic example room made by maps/make_example.py. DO NOT EDIT: run python maps/make_example.py
# mapkeeper keepout make example_room.yaml --from -0.17 0.07 (free = pixel >= 250, 4-connected)
image: example_room_keepout.pgm
mode: scale
resolution: 0.05
origin: [-1.358, -3.109, 0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.25
