---
galaxy_info:
  role_name: mapkeeper_install
  author: mapkeeper
  description: Installs mapkeeper on robots from a wheelhouse built on the controller (robots may be offline).
  license: Apache-2.0
  min_ansible_version: "2.16"
  platforms:
    - name: Ubuntu
      versions: [jammy]
    - name: Debian
      versions: [bookworm]
dependencies: []
