---
galaxy_info:
  role_name: mapkeeper
  author: mapkeeper
  description: Loads a robot's mapkeeper spec on the controller and sets the on-robot paths every other role uses.
  license: Apache-2.0
  min_ansible_version: "2.16"
  platforms:
    - name: Ubuntu
      versions: [jammy]
    - name: Debian
      versions: [bookworm]
dependencies: []
