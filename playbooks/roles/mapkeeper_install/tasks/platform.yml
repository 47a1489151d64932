---
- name: Create the wheelhouse folder of platform {{ mapkeeper_install_platform.key }}
  ansible.builtin.file:
    path: "{{ mapkeeper_work_dir }}/wheelhouse/{{ mapkeeper_install_platform.key }}"
    state: directory
    mode: "0755"
  changed_when: false

- name: Write the constraints (the robot's distro versions) of {{ mapkeeper_install_platform.key }}
  ansible.builtin.copy:
    dest: "{{ mapkeeper_work_dir }}/wheelhouse/{{ mapkeeper_install_platform.key }}.constraints.txt"
    content: "{{ (mapkeeper_install_platform.constraints + ['']) | join('\n') }}"
    mode: "0644"
  changed_when: false

- name: Download binary wheels for {{ mapkeeper_install_platform.key }}
  ansible.builtin.command:
    argv:
      - "{{ mapkeeper_controller_python }}"
      - -m
      - pip
      - download
      - --quiet
      - --only-binary=:all:
      - --platform
      - "{{ mapkeeper_install_manylinux }}_{{ mapkeeper_install_platform.machine }}"
      - --python-version
      - "{{ mapkeeper_install_platform.python }}"
      - --implementation
      - cp
      - --abi
      - "cp{{ mapkeeper_install_platform.python | replace('.', '') }}"
      - --constraint
      - "{{ mapkeeper_work_dir }}/wheelhouse/{{ mapkeeper_install_platform.key }}.constraints.txt"
      - --dest
      - "{{ mapkeeper_work_dir }}/wheelhouse/{{ mapkeeper_install_platform.key }}/.download"
      - "{{ mapkeeper_wheel }}"
    creates: "{{ mapkeeper_work_dir }}/wheelhouse/{{ mapkeeper_install_platform.key }}/.download"
  changed_when: false

- name: Find the downloaded wheels of {{ mapkeeper_install_platform.key }}
  ansible.builtin.find:
    paths: "{{ mapkeeper_work_dir }}/wheelhouse/{{ mapkeeper_install_platform.key }}/.download"
    patterns: "*.whl"
  register: mapkeeper_install_downloaded

- name: Keep only what the robot's distro does not provide (and not mapkeeper itself)
  vars:
    wheel_dist: "{{ item.path | basename | regex_replace('-.*$', '') | lower | replace('_', '-') }}"
    skip: "{{ (mapkeeper_install_platform.system + ['mapkeeper']) | map('lower') | map('replace', '_', '-') | list }}"
  ansible.builtin.copy:
    src: "{{ item.path }}"
    dest: "{{ mapkeeper_work_dir }}/wheelhouse/{{ mapkeeper_install_platform.key }}/{{ item.path | basename }}"
    mode: "0644"
  changed_when: false
  when: wheel_dist not in skip
  loop: "{{ mapkeeper_install_downloaded.files }}"
  loop_control:
    label: "{{ item.path | basename }}"
