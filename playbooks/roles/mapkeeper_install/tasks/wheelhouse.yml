---
# Runs once on the controller for the whole play: one mapkeeper wheel, one dependency set per platform.
- name: Build mapkeeper's wheel from the controller's checkout
  ansible.builtin.command:
    argv:
      - "{{ mapkeeper_controller_python }}"
      - -m
      - pip
      - wheel
      - --quiet
      - --no-deps
      - --wheel-dir
      - "{{ mapkeeper_work_dir }}/wheels"
      - "{{ mapkeeper_source }}"
  environment:
    SOURCE_DATE_EPOCH: "{{ mapkeeper_install_source_date_epoch }}"
  changed_when: false  # controller-side staging; what changes on a robot is reported by the copy below

- name: Find the wheel just built
  ansible.builtin.find:
    paths: "{{ mapkeeper_work_dir }}/wheels"
    patterns: mapkeeper-*.whl
  register: mapkeeper_install_wheels

- name: Pick the newest mapkeeper wheel
  ansible.builtin.set_fact:
    mapkeeper_wheel: "{{ (mapkeeper_install_wheels.files | sort(attribute='mtime') | last).path }}"

- name: Download the dependencies' wheels for each robot platform
  ansible.builtin.include_tasks: platform.yml
  loop: "{{ ansible_play_hosts | map('extract', hostvars, 'mapkeeper_platform') | unique(attribute='key') }}"
  loop_control:
    loop_var: mapkeeper_install_platform
    label: "{{ mapkeeper_install_platform.key }}"
