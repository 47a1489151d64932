---
- name: Check that a spec is named for this robot
  ansible.builtin.assert:
    that:
      - mapkeeper_spec is defined
      - mapkeeper_spec is file
    fail_msg: "{{ inventory_hostname }}: mapkeeper_spec must name the robot's spec on the controller (host_vars)"
    quiet: true

- name: Render the robots' files on the controller (only those whose spec or mapkeeper changed)
  ansible.builtin.command:
    argv:
      - "{{ mapkeeper_controller_python }}"
      - "{{ role_path }}/files/render_fleet.py"
      - --source
      - "{{ mapkeeper_source }}"
      - --work
      - "{{ mapkeeper_work_dir }}/render"
    stdin: "{{ dict(ansible_play_hosts | zip(ansible_play_hosts | map('extract', hostvars, 'mapkeeper_spec'))) | to_json }}"
  run_once: true  # one process renders the whole play's fleet
  delegate_to: localhost
  check_mode: false
  changed_when: false  # controller-side staging; what changes on a robot is reported by the deploy
  register: mapkeeper_render_fleet

- name: Stop on a spec that does not validate
  vars:
    mapkeeper_render: "{{ (mapkeeper_render_fleet.stdout | from_json).robots[inventory_hostname] }}"
  ansible.builtin.assert:
    that: mapkeeper_render.error is none
    fail_msg: "{{ inventory_hostname }}: {{ mapkeeper_render.error }}"
    quiet: true

- name: Read the resolved spec render wrote (the validated spec, every default applied)
  vars:
    mapkeeper_fleet: "{{ mapkeeper_render_fleet.stdout | from_json }}"
    mapkeeper_render: "{{ mapkeeper_fleet.robots[inventory_hostname] }}"
  ansible.builtin.set_fact:
    mapkeeper_rendered: "{{ mapkeeper_render.dir }}"
    mapkeeper_spec_sha256: "{{ mapkeeper_render.spec_sha256 }}"
    mapkeeper_source_hash: "{{ mapkeeper_fleet.source_hash }}"
    mapkeeper_resolved: "{{ lookup('ansible.builtin.file', mapkeeper_render.dir ~ '/spec.resolved.json') | from_json }}"

- name: Set the spec's values and the on-robot paths the roles use (all from the resolved spec)
  ansible.builtin.set_fact:
    mapkeeper_robot: "{{ mapkeeper_resolved.spec.robot }}"
    mapkeeper_services: "{{ mapkeeper_resolved.spec.services }}"
    mapkeeper_maps: "{{ mapkeeper_resolved.spec.maps }}"
    mapkeeper_names: "{{ mapkeeper_resolved.names }}"
    mapkeeper_on_robot: "{{ mapkeeper_resolved.on_robot }}"
    mapkeeper_prefix: "{{ mapkeeper_resolved.on_robot.prefix }}"
    mapkeeper_venv: "{{ mapkeeper_resolved.on_robot.venv }}"
    mapkeeper_cli: "{{ mapkeeper_resolved.on_robot.cli }}"
    mapkeeper_spec_on_robot: "{{ mapkeeper_resolved.on_robot.spec }}"
