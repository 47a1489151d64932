description: the scripts work on the spec's maps directory and names
outcome: change
patch: {maps: {directory: /srv/maps, original: room_20261101, kept: kept}}
