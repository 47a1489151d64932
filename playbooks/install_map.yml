---
# Make each robot's first map its kept graph, once (the seed's install_live_map.sh, through the store).
# A robot that already keeps a graph is left untouched.
#   ansible-playbook install_map.yml [-l ROBOT] [-e mapkeeper_maps_first_map_dir=/path/with/room_20260928.*]
- name: Install the first map as the kept graph
  hosts: fleet
  gather_facts: false
  tasks:
    - name: Install the first map
      ansible.builtin.include_role:
        name: mapkeeper_maps
        tasks_from: install_first
