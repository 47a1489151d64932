---
galaxy_info:
  role_name: mapkeeper_maps
  author: mapkeeper
  description: The robot's map store through mapkeeper - first map, backups, restores, keepout masks.
  license: Apache-2.0
  min_ansible_version: "2.16"
  platforms:
    - name: Ubuntu
      versions: [jammy]
    - name: Debian
      versions: [bookworm]
dependencies:
  - role: mapkeeper
