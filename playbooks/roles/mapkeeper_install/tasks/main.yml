---
- name: Read the robot's machine, Python and distro packages
  ansible.builtin.script:
    cmd: "probe_python.py {{ mapkeeper_install_system_dists | map('quote') | join(' ') }}"
    executable: /usr/bin/python3
  changed_when: false
  check_mode: false
  register: mapkeeper_install_probe

- name: Describe the wheelhouse this robot needs
  vars:
    probe: "{{ mapkeeper_install_probe.stdout | from_json }}"
    constraints: "{{ probe.system | dict2items | map(attribute='key') | zip(probe.system.values()) | map('join', '==') | sort }}"
  ansible.builtin.set_fact:
    mapkeeper_platform:
      machine: "{{ probe.machine }}"
      python: "{{ probe.python }}"
      constraints: "{{ constraints }}"
      system: "{{ probe.system.keys() | list }}"
      key: >-
        {{ probe.machine }}-cp{{ probe.python | replace('.', '') }}-{{
        (constraints + [lookup('ansible.builtin.file', mapkeeper_source ~ '/pyproject.toml')]) | join('\n') | hash('sha1') | truncate(12, end='') }}

- name: Check that the distro provides what must not come from a wheel
  ansible.builtin.assert:
    that: item in mapkeeper_platform.system
    fail_msg: >-
      {{ inventory_hostname }}: {{ item }} is not installed for /usr/bin/python3; install the distro's package
      (python3-{{ item | lower }}) — mapkeeper uses the system's {{ item }} like the rest of ROS 2
    quiet: true
  loop: "{{ mapkeeper_install_required_system_dists }}"

- name: Build the wheelhouses on the controller
  ansible.builtin.include_tasks: wheelhouse.yml
  args:
    apply:
      run_once: true
      delegate_to: localhost
      check_mode: false

- name: Install mapkeeper on the robot
  ansible.builtin.include_tasks: robot.yml
