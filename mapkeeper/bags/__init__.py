"""Recorded drives: `mapkeeper bag check` and `mapkeeper bag map` (rosbags, an optional extra).

:mod:`.reader` opens every bag flavour (rosbag2 sqlite3 / mcap, compressed or not, with or without
definitions, and ROS 1); next to it :mod:`.decode` gives the checks each message type they read
(:mod:`._cdr`'s fast path straight from CDR bytes, rosbags otherwise). :mod:`.collect` is the single
streaming pass, :mod:`.tftree` the geometry of the recorded TF tree, :mod:`.motion` the
phantom-motion and plugged-in detectors, :mod:`.checks` the checks (one list, :data:`.checks.CHECKS`)
over :mod:`.settings` (spec or stock values) into a :mod:`.report`; :mod:`.export` writes an
OccupancyGrid as a map. Nothing here imports rosbags at import time of :mod:`mapkeeper.cli`; the
command handlers import these modules when run.
"""
