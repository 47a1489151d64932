---
# install_first: a controller folder holding the first map (<maps.original>.posegraph, .data, .yaml, image)
# to copy onto the robot before installing it; empty when the first map is already on the robot.
mapkeeper_maps_first_map_dir: ""
# backup: where bundles land on the controller (<backup_dir>/<UTC stamp>/<robot>/maps.tar + SHA256SUMS).
mapkeeper_maps_backup_dir: "{{ backup_dir | default(playbook_dir ~ '/../backups') }}"
# restore: exactly one of a version stamp from the robot's own history or a backup bundle on the controller.
mapkeeper_maps_restore_version: ""
mapkeeper_maps_restore_backup: ""
mapkeeper_maps_restore_confirm: true
# keepout: the mask's YAML on the controller (its image next to it).
mapkeeper_maps_keepout_mask: ""
