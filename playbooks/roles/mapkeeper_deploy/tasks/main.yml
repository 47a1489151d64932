---
- name: Count the robot's held packages before anything else
  ansible.builtin.command:
    argv: [dpkg, --get-selections]
  changed_when: false
  check_mode: false
  register: mapkeeper_deploy_selections_before

- name: Render the robot's files on the controller
  ansible.builtin.command:
    argv:
      - "{{ mapkeeper_controller_python }}"
      - -m
      - mapkeeper
      - render
      - "{{ mapkeeper_spec }}"
      - --out
      - "{{ mapkeeper_work_dir }}/render/{{ inventory_hostname }}"
  environment: "{{ mapkeeper_controller_env }}"
  delegate_to: localhost
  check_mode: false
  changed_when: false  # controller-side staging; the copies below report what changes on the robot

- name: Read the rendered files' manifest
  vars:
    rendered: "{{ mapkeeper_work_dir }}/render/{{ inventory_hostname }}"
    manifest: "{{ lookup('ansible.builtin.file', rendered ~ '/MANIFEST.json') | from_json }}"
  ansible.builtin.set_fact:
    mapkeeper_deploy_rendered: "{{ rendered }}"
    mapkeeper_deploy_ros_files: "{{ manifest.keys() | select('match', '^(config|launch)/') | list }}"
    mapkeeper_deploy_scripts: "{{ manifest.keys() | select('match', '^scripts/') | list }}"
    mapkeeper_deploy_units: "{{ manifest.keys() | select('match', '^systemd/') | list }}"
    mapkeeper_deploy_package_dir: "{{ mapkeeper_robot.workspace }}/src/{{ mapkeeper_robot.package }}"

- name: Install mapkeeper
  ansible.builtin.include_role:
    name: mapkeeper_install

- name: Create the robot user's folders
  ansible.builtin.file:
    path: "{{ item }}"
    state: directory
    owner: "{{ mapkeeper_robot.user }}"
    group: "{{ mapkeeper_robot.user }}"
    mode: "0755"
  loop:
    - "{{ mapkeeper_deploy_package_dir }}/config"
    - "{{ mapkeeper_deploy_package_dir }}/launch"
    - "{{ mapkeeper_robot.home }}/setup"
    - "{{ mapkeeper_maps.directory }}"
  become: true

- name: Create the system folders
  ansible.builtin.file:
    path: "{{ item }}"
    state: directory
    owner: root
    group: root
    mode: "0755"
  loop:
    - "{{ mapkeeper_spec_dir }}"
    - "{{ mapkeeper_deploy_unit_staging }}"
    - "{{ mapkeeper_prefix }}/bin"
  become: true

- name: Install the config and launch files into the workspace package
  ansible.builtin.copy:
    src: "{{ mapkeeper_deploy_rendered }}/{{ item }}"
    dest: "{{ mapkeeper_deploy_package_dir }}/{{ item }}"
    owner: "{{ mapkeeper_robot.user }}"
    group: "{{ mapkeeper_robot.user }}"
    mode: "0644"
  loop: "{{ mapkeeper_deploy_ros_files }}"
  become: true
  register: mapkeeper_deploy_ros_copy
  notify:
    - Mapkeeper rebuild workspace
    - Mapkeeper restart changed services

- name: Install the scripts into ~/setup
  ansible.builtin.copy:
    src: "{{ mapkeeper_deploy_rendered }}/{{ item }}"
    dest: "{{ mapkeeper_robot.home }}/setup/{{ item | basename }}"
    owner: "{{ mapkeeper_robot.user }}"
    group: "{{ mapkeeper_robot.user }}"
    mode: "0755"
  loop: "{{ mapkeeper_deploy_scripts }}"
  become: true

- name: Install the spec the robot's mapkeeper reads
  ansible.builtin.copy:
    src: "{{ mapkeeper_spec }}"
    dest: "{{ mapkeeper_spec_on_robot }}"
    owner: root
    group: root
    mode: "0644"
  become: true
  register: mapkeeper_deploy_spec_copy
  notify: Mapkeeper restart changed services

- name: Install the unit checker
  ansible.builtin.copy:
    src: mapkeeper-verify-unit
    dest: "{{ mapkeeper_prefix }}/bin/mapkeeper-verify-unit"
    owner: root
    group: root
    mode: "0755"
  become: true

- name: Stage the rendered units (each is verified next to the others)
  ansible.builtin.copy:
    src: "{{ mapkeeper_deploy_rendered }}/{{ item }}"
    dest: "{{ mapkeeper_deploy_unit_staging }}/{{ item | basename }}"
    owner: root
    group: root
    mode: "0644"
  loop: "{{ mapkeeper_deploy_units }}"
  become: true

- name: Install the units (systemd-analyze verify first)
  ansible.builtin.copy:
    src: "{{ mapkeeper_deploy_rendered }}/{{ item }}"
    dest: "/etc/systemd/system/{{ item | basename }}"
    owner: root
    group: root
    mode: "0644"
    validate: "{{ mapkeeper_prefix }}/bin/mapkeeper-verify-unit %s {{ item | basename }} {{ mapkeeper_deploy_unit_staging }}"
  loop: "{{ mapkeeper_deploy_units }}"
  become: true
  register: mapkeeper_deploy_unit_copy
  notify:
    - Mapkeeper daemon-reload
    - Mapkeeper restart changed services

- name: Work out which services restart (only those whose files changed)
  vars:
    by_role: "{{ mapkeeper_deploy_started_services | map('extract', mapkeeper_services) | list }}"
    changed_units: >-
      {{ mapkeeper_deploy_unit_copy.results | select('changed') | map(attribute='item') | map('basename')
         | map('regex_replace', '\.service$', '') | list }}
    nav: "{{ [mapkeeper_services.navigation] if mapkeeper_deploy_ros_copy is changed else [] }}"
    sup: "{{ [mapkeeper_services.supervisor] if (mapkeeper_deploy_spec_copy is changed or mapkeeper_install_changed | bool) else [] }}"
  ansible.builtin.set_fact:
    mapkeeper_deploy_restart: "{{ by_role | select('in', changed_units + nav + sup) | list }}"

- name: Apply the changes (reload, rebuild, restart) before checking the services
  ansible.builtin.meta: flush_handlers

- name: Keep the services enabled and running
  ansible.builtin.systemd_service:
    name: "{{ mapkeeper_services[item] }}.service"
    enabled: true
    state: started
  loop: "{{ mapkeeper_deploy_started_services }}"
  become: true

- name: Count the held packages again
  ansible.builtin.command:
    argv: [dpkg, --get-selections]
  changed_when: false
  check_mode: false
  register: mapkeeper_deploy_selections_after

- name: Check that no held package was touched
  vars:
    before: "{{ mapkeeper_deploy_selections_before.stdout_lines | select('search', '\\shold$') | list }}"
    after: "{{ mapkeeper_deploy_selections_after.stdout_lines | select('search', '\\shold$') | list }}"
  ansible.builtin.assert:
    that: before == after
    fail_msg: "{{ inventory_hostname }}: held packages changed during the deploy: {{ before | symmetric_difference(after) }}"
    success_msg: "{{ before | length }} held package(s) untouched"
