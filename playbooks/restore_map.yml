---
# Restore ONE robot's kept map, from its history or from a backup bundle. Destructive: it asserts its
# inputs, asks first (skip with -e mapkeeper_maps_restore_confirm=false), and always starts navigation again.
#   ansible-playbook restore_map.yml -l ROBOT -e mapkeeper_maps_restore_version=STAMP
#   ansible-playbook restore_map.yml -l ROBOT -e mapkeeper_maps_restore_backup=backups/<stamp>/<robot>/maps.tar
- name: Restore a robot's kept map
  hosts: fleet
  gather_facts: false
  serial: 1
  tasks:
    - name: Restore the kept map
      ansible.builtin.include_role:
        name: mapkeeper_maps
        tasks_from: restore
