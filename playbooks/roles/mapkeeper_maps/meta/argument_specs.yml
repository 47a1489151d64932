---
argument_specs:
  main:
    short_description: Nothing by itself; use one of the entry points (install_first, backup, restore, keepout).
    options: {}
  install_first:
    short_description: Make the first map the kept graph, once (`mapkeeper maps install-first`); never overwrites.
    options:
      mapkeeper_maps_first_map_dir:
        type: str
        default: ""
        description: Controller folder with the first map's files to copy first (existing files on the robot are kept).
  backup:
    short_description: Fetch the store's export bundle into a dated folder on the controller, verified by sha256.
    options:
      mapkeeper_maps_backup_dir:
        type: path
        description: Controller folder that receives <UTC stamp>/<robot>/maps.tar, SHA256SUMS and report.html.
  restore:
    short_description: Restore one robot's kept map from its history or from a backup bundle.
    description:
      - Asserts its inputs, asks for confirmation, stops navigation, restores through mapkeeper (checksums verified)
        and starts navigation again in an always block. The store leaves the kept map untouched when the restore fails.
    options:
      mapkeeper_maps_restore_version:
        type: str
        default: ""
        description: A version stamp from `mapkeeper maps list` on the robot.
      mapkeeper_maps_restore_backup:
        type: str
        default: ""
        description: A bundle written by backup_maps.yml (controller path); its SHA256SUMS is checked when present.
      mapkeeper_maps_restore_confirm:
        type: bool
        default: true
        description: Ask before stopping navigation (set false in automation).
  keepout:
    short_description: Install a keepout mask under the live map's name after `mapkeeper keepout check` passes.
    options:
      mapkeeper_maps_keepout_mask:
        type: str
        required: true
        description: The mask's YAML on the controller (its image next to it, named by the YAML's image field).
