"""Recorded drives: `mapkeeper bag check` and `mapkeeper bag map` (rosbags, an optional extra).

A package rather than one ``bags.py`` because it grew: :mod:`.reader` opens every bag flavour
(rosbag2 sqlite3 / mcap, compressed or not, with or without definitions, and ROS 1),
:mod:`._cdr` reads the few fields the checks need straight from CDR bytes, :mod:`.motion` holds
the phantom-motion and plugged-in detectors, :mod:`.checks` the single streaming pass and the
checks, :mod:`.export` the OccupancyGrid export. Nothing here imports rosbags at import time
of :mod:`mapkeeper.cli`; the command handlers import these modules when run.
"""
