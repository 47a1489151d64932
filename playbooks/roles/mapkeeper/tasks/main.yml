---
- name: Check that a spec is named for this robot
  ansible.builtin.assert:
    that:
      - mapkeeper_spec is defined
      - mapkeeper_spec is file
    fail_msg: "{{ inventory_hostname }}: mapkeeper_spec must name the robot's spec on the controller (host_vars)"
    quiet: true

- name: Load the robot's spec
  ansible.builtin.set_fact:
    mapkeeper_spec_data: "{{ lookup('ansible.builtin.file', mapkeeper_spec) | from_yaml }}"

- name: Set the spec's values the roles use
  ansible.builtin.set_fact:
    mapkeeper_robot: "{{ mapkeeper_spec_data.robot }}"
    mapkeeper_services: "{{ mapkeeper_spec_data.services }}"
    mapkeeper_maps: "{{ mapkeeper_spec_data.maps }}"
    mapkeeper_spec_on_robot: "{{ mapkeeper_spec_dir }}/{{ mapkeeper_spec_data.robot.name }}.yaml"
    mapkeeper_controller_env:
      PYTHONPATH: "{{ mapkeeper_source }}"
      PYTHONDONTWRITEBYTECODE: "1"
