---
- name: Create mapkeeper's folders on the robot
  ansible.builtin.file:
    path: "{{ item }}"
    state: directory
    owner: root
    group: root
    mode: "0755"
  loop:
    - "{{ mapkeeper_prefix }}"
    - "{{ mapkeeper_prefix }}/wheels"
    - "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_platform.key }}"
  become: true

- name: Copy the dependency wheels for this robot's platform
  ansible.builtin.copy:
    src: "{{ mapkeeper_install_wheelhouse.deps }}"
    dest: "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_platform.key }}.tar"
    owner: root
    group: root
    mode: "0644"
  become: true

- name: Unpack the dependency wheels
  ansible.builtin.unarchive:
    src: "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_platform.key }}.tar"
    dest: "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_platform.key }}"
    remote_src: true
    creates: "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_platform.key }}/{{ mapkeeper_install_wheelhouse.deps_files | first }}"
  become: true
  when: mapkeeper_install_wheelhouse.deps_files | length > 0

- name: Copy mapkeeper's wheel
  ansible.builtin.copy:
    src: "{{ mapkeeper_install_wheelhouse.wheel }}"
    dest: "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_wheelhouse.wheel | basename }}"
    owner: root
    group: root
    mode: "0644"
  become: true
  register: mapkeeper_install_wheel_copy

- name: Create the venv (with the distro's packages visible)
  ansible.builtin.command:
    argv: [/usr/bin/python3, -m, venv, --system-site-packages, "{{ mapkeeper_venv }}"]
    creates: "{{ mapkeeper_venv }}/bin/python"
  become: true

- name: Install mapkeeper and its dependencies offline
  ansible.builtin.command:
    argv:
      - "{{ mapkeeper_venv }}/bin/python"
      - -m
      - pip
      - install
      - --no-index
      - --disable-pip-version-check
      - --find-links
      - "{{ mapkeeper_prefix }}/wheels"
      - --find-links
      - "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_platform.key }}"
      - "mapkeeper=={{ mapkeeper_install_wheelhouse.version }}"
  become: true
  register: mapkeeper_install_pip
  changed_when: "'Successfully installed' in mapkeeper_install_pip.stdout"

- name: Reinstall mapkeeper when its wheel changed under the same version
  ansible.builtin.command:
    argv:
      - "{{ mapkeeper_venv }}/bin/python"
      - -m
      - pip
      - install
      - --no-index
      - --no-deps
      - --force-reinstall
      - --disable-pip-version-check
      - "{{ mapkeeper_prefix }}/wheels/{{ mapkeeper_install_wheelhouse.wheel | basename }}"
  become: true
  when:
    - mapkeeper_install_wheel_copy is changed
    - mapkeeper_install_pip is not changed
  changed_when: true

- name: Record whether mapkeeper changed on this robot
  ansible.builtin.set_fact:
    mapkeeper_install_changed: "{{ mapkeeper_install_wheel_copy is changed or mapkeeper_install_pip is changed }}"
