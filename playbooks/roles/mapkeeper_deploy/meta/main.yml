---
galaxy_info:
  role_name: mapkeeper_deploy
  author: mapkeeper
  description: Renders a robot's files with mapkeeper on the controller and installs them, mapkeeper and its units.
  license: Apache-2.0
  min_ansible_version: "2.16"
  platforms:
    - name: Ubuntu
      versions: [jammy]
    - name: Debian
      versions: [bookworm]
dependencies:
  - role: mapkeeper
