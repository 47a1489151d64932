---
# Install a keepout mask as <live>_keepout.* next to the live map, after `mapkeeper keepout check`
# passes against the robot's current map. Navigation picks it up by name at its next start.
#   ansible-playbook keepout.yml -l ROBOT -e mapkeeper_maps_keepout_mask=maps/room_20260928_keepout.yaml
- name: Install a keepout mask
  hosts: fleet
  gather_facts: false
  tasks:
    - name: Install the keepout mask
      ansible.builtin.include_role:
        name: mapkeeper_maps
        tasks_from: keepout
