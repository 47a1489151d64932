---
# Back up every robot's map store into <backup_dir>/<UTC stamp>/<robot>/maps.tar (+ SHA256SUMS, export.json,
# report.html: `mapkeeper maps report --from-bundle` on the controller).
#   ansible-playbook backup_maps.yml [-l ROBOT] [-e backup_dir=/srv/robot-maps]
- name: Back up the robots' maps
  hosts: fleet
  gather_facts: false
  tasks:
    - name: Back up the map store
      ansible.builtin.include_role:
        name: mapkeeper_maps
        tasks_from: backup
