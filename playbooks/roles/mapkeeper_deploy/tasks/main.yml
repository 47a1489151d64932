---
# One probe reads the robot, the controller compares, and only what differs is touched: an unchanged robot
# costs one module call (issue 16). Every on-robot path comes from the resolved spec (mapkeeper/onrobot.py).
- name: Plan the robot's files and folders
  vars:
    verify_unit: "{{ role_path }}/files/mapkeeper-verify-unit"
    user: "{{ mapkeeper_robot.user }}"
    mine: {owner: root, group: root, mode: "0755"}
    theirs: {owner: "{{ user }}", group: "{{ user }}", mode: "0755"}
  ansible.builtin.set_fact:
    mapkeeper_deploy_files: >-
      {{ [{'src': verify_unit, 'dest': mapkeeper_on_robot.verify_unit, 'owner': 'root',
           'group': 'root', 'mode': '0755', 'kind': 'tool', 'backup': false,
           'sha256': lookup('ansible.builtin.file', verify_unit, rstrip=false) | hash('sha256')}]
         + mapkeeper_resolved.install
         + [{'src': mapkeeper_spec, 'dest': mapkeeper_spec_on_robot, 'owner': 'root', 'group': 'root',
             'mode': '0644', 'kind': 'spec', 'backup': true, 'sha256': mapkeeper_spec_sha256}] }}
    mapkeeper_deploy_dirs: >-
      {{ [theirs | combine({'path': mapkeeper_on_robot.package_dir ~ '/config'}),
          theirs | combine({'path': mapkeeper_on_robot.package_dir ~ '/launch'}),
          theirs | combine({'path': mapkeeper_on_robot.setup_dir}),
          theirs | combine({'path': mapkeeper_maps.directory}),
          mine | combine({'path': mapkeeper_on_robot.spec_dir}),
          mine | combine({'path': mapkeeper_on_robot.unit_staging}),
          mine | combine({'path': mapkeeper_prefix}),
          mine | combine({'path': mapkeeper_on_robot.verify_unit | dirname}),
          mine | combine({'path': mapkeeper_on_robot.wheels})] }}
    mapkeeper_deploy_units: >-
      {{ mapkeeper_resolved.install | selectattr('kind', 'eq', 'unit') | map(attribute='service')
         | map('regex_replace', '$', '.service') | list }}
    mapkeeper_deploy_started: >-
      {{ mapkeeper_deploy_started_services | map('extract', mapkeeper_services) | map('regex_replace', '$', '.service') | list }}

- name: Read the robot in one call (files, folders, units, held packages, Python, mapkeeper's install)
  mapkeeper_probe:
    files: "{{ mapkeeper_deploy_files }}"
    generated_mark: "{{ mapkeeper_resolved.generated_mark }}"
    dirs: "{{ mapkeeper_deploy_dirs }}"
    units: "{{ mapkeeper_deploy_units }}"
    hash_dirs: ["{{ mapkeeper_on_robot.wheels }}"]
    list_dirs: ["{{ mapkeeper_on_robot.wheels }}"]
    read: ["{{ mapkeeper_on_robot.install_stamp }}", "{{ mapkeeper_on_robot.restart_pending }}"]
    exists: "{{ [mapkeeper_venv ~ '/bin/python'] + mapkeeper_resolved.launch_opens }}"
    dists: "{{ mapkeeper_install_system_dists }}"
    held: true
  become: true
  register: mapkeeper_deploy_probe

- name: Make the folders that are missing or wrong
  mapkeeper_files:
    dirs: "{{ mapkeeper_deploy_dirs | selectattr('path', 'in', mapkeeper_deploy_probe.dirs_wrong) }}"
  become: true
  when: mapkeeper_deploy_probe.dirs_wrong | length > 0

- name: Install mapkeeper
  ansible.builtin.import_role:  # static, so its defaults (the distro's distributions) are known to the probe above
    name: mapkeeper_install
  vars:
    mapkeeper_install_probe: "{{ mapkeeper_deploy_probe }}"

- name: Work out what the changes need (reload, rebuild, restarts)
  vars:
    todo: "{{ mapkeeper_deploy_files | selectattr('dest', 'in', mapkeeper_deploy_probe.differ) | list }}"
    kinds: "{{ todo | map(attribute='kind') | unique }}"
    units: "{{ todo | selectattr('kind', 'eq', 'unit') | map(attribute='service') | map('regex_replace', '$', '.service') | list }}"
    states: "{{ mapkeeper_deploy_probe.units }}"
    stale: "{{ states | dict2items | selectattr('value.reload') | map(attribute='key') | list }}"
    missing: "{{ mapkeeper_deploy_probe.missing | select('in', mapkeeper_resolved.launch_opens) | list }}"
    rebuild: "{{ mapkeeper_deploy_colcon_build | bool and ('ros' in kinds or missing | length > 0) }}"
    nav: "{{ [mapkeeper_services.navigation ~ '.service'] if ('ros' in kinds or rebuild) else [] }}"
    sup: "{{ [mapkeeper_services.supervisor ~ '.service'] if ('spec' in kinds or mapkeeper_install_changed | bool) else [] }}"
    pending: "{{ (mapkeeper_deploy_probe.read[mapkeeper_on_robot.restart_pending] | default('', true)).split() }}"
    active: "{{ states | dict2items | selectattr('value.active', 'eq', 'active') | map(attribute='key') | list }}"
    running: >-
      {{ states | dict2items | selectattr('value.enabled', 'eq', 'enabled') | selectattr('value.active', 'eq', 'active')
         | map(attribute='key') | list }}
    due: "{{ mapkeeper_deploy_started | select('in', units + stale + nav + sup + pending) | list }}"
  ansible.builtin.set_fact:
    mapkeeper_deploy_todo: "{{ todo }}"
    mapkeeper_deploy_changed: "{{ todo | length > 0 or mapkeeper_install_changed | bool }}"
    mapkeeper_deploy_reload: "{{ units | length > 0 or stale | length > 0 }}"
    mapkeeper_deploy_rebuild: "{{ rebuild }}"
    mapkeeper_deploy_due: "{{ due }}"
    mapkeeper_deploy_restart: "{{ due | select('in', active) | list }}"
    mapkeeper_deploy_start: "{{ mapkeeper_deploy_started | reject('in', running) | list }}"
    # the restarts due are written with the files: a run that fails before them leaves them to the next
    mapkeeper_deploy_pending: >-
      {{ [{'dest': mapkeeper_on_robot.restart_pending, 'content': due | join(' '), 'owner': 'root',
           'group': 'root', 'mode': '0644'}] if (due and due != pending and not ansible_check_mode) else [] }}

- name: Install the files that differ, in one call (the robot's own files are backed up first)
  mapkeeper_files:
    files: "{{ mapkeeper_deploy_pending + mapkeeper_deploy_todo }}"
    src_dir: "{{ mapkeeper_rendered }}"
    generated_mark: "{{ mapkeeper_resolved.generated_mark }}"
  become: true
  when: mapkeeper_deploy_todo | length > 0 or mapkeeper_deploy_pending | length > 0
  register: mapkeeper_deploy_installed

- name: Say which of the robot's own files were replaced, and where each one is kept
  vars:
    replaced: "{{ mapkeeper_deploy_installed.files | default([]) | selectattr('foreign') | list }}"
  ansible.builtin.debug:
    msg: >-
      {{ replaced | map(attribute='dest')
         | zip(replaced | map(attribute='backup_file', default='(check mode: a backup would be kept)'))
         | map('join', " was not written by mapkeeper (no DO NOT EDIT header): replaced; the robot's version is kept as ")
         | list }}
  when: replaced | length > 0

- name: Rebuild the workspace package (the seed's colcon build --packages-select)
  ansible.builtin.shell:
    cmd: >-
      source /opt/ros/{{ mapkeeper_robot.ros_distro }}/setup.bash &&
      colcon build --packages-select {{ mapkeeper_robot.package | quote }}
    chdir: "{{ mapkeeper_robot.workspace }}"
    executable: /bin/bash
  become: true
  become_user: "{{ mapkeeper_robot.user }}"
  when: mapkeeper_deploy_rebuild | bool
  changed_when: true

- name: Read the robot again after the changes (launch files' paths, held packages)
  mapkeeper_probe:
    exists: "{{ mapkeeper_resolved.launch_opens }}"
    held: true
  become: true
  when: (mapkeeper_deploy_changed | bool or mapkeeper_deploy_rebuild | bool) and not ansible_check_mode
  register: mapkeeper_deploy_after

- name: Check that every file the launch files open is there
  vars:
    state: "{{ mapkeeper_deploy_after if mapkeeper_deploy_after is not skipped else mapkeeper_deploy_probe }}"
    missing: "{{ state.missing | select('in', mapkeeper_resolved.launch_opens) | list }}"
  ansible.builtin.assert:
    that: missing | length == 0
    fail_msg: >-
      {{ inventory_hostname }}: the launch files open {{ missing | join(', ') }}, which {{ 'is' if missing | length == 1
      else 'are' }} not there after `colcon build --packages-select {{ mapkeeper_robot.package }}`: the package's
      setup.py must install every file of config/ and launch/ (data_files, e.g. glob('config/*')). Nothing was
      restarted; the next deploy rebuilds the package and restarts what is due.
    quiet: true
  when: not ansible_check_mode

- name: Apply the unit changes, restart what changed, keep the services enabled and running
  ansible.builtin.command:  # noqa: command-instead-of-module - one systemctl call for every unit, not one module call each
    argv:
      - /bin/sh
      - -ec
      - |
        {% if mapkeeper_deploy_reload %}systemctl daemon-reload{% endif %}

        {% if mapkeeper_deploy_restart %}systemctl restart {{ mapkeeper_deploy_restart | map('quote') | join(' ') }}{% endif %}

        {% if mapkeeper_deploy_start %}systemctl enable --now {{ mapkeeper_deploy_start | map('quote') | join(' ') }}{% endif %}

        rm -f {{ mapkeeper_on_robot.restart_pending | quote }}
  become: true
  when: mapkeeper_deploy_reload | bool or mapkeeper_deploy_due | length > 0 or mapkeeper_deploy_start | length > 0
  changed_when: true

- name: Check that no held package was touched
  vars:
    before: "{{ mapkeeper_deploy_probe.held }}"
    after: "{{ mapkeeper_deploy_after.held if mapkeeper_deploy_after is not skipped else before }}"
  ansible.builtin.assert:
    that: before == after
    fail_msg: "{{ inventory_hostname }}: held packages changed during the deploy: {{ before | symmetric_difference(after) }}"
    success_msg: "{{ before | length }} held package(s) untouched"
