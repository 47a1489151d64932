---
- name: Describe the wheelhouse this robot needs
  vars:
    probe: "{{ mapkeeper_install_probe.platform }}"
    constraints: "{{ probe.system | dict2items | map(attribute='key') | zip(probe.system.values()) | map('join', '==') | sort }}"
  ansible.builtin.set_fact:
    mapkeeper_install_platform:
      machine: "{{ probe.machine }}"
      python: "{{ probe.python }}"
      constraints: "{{ constraints }}"
      system: "{{ probe.system.keys() | list }}"
      key: >-
        {{ probe.machine }}-cp{{ probe.python | replace('.', '') }}-{{
        (constraints + [lookup('ansible.builtin.file', mapkeeper_source ~ '/pyproject.toml')]) | join('\n') | hash('sha1') | truncate(12, end='') }}

- name: Check that the distro provides what must not come from a wheel
  vars:
    missing: "{{ mapkeeper_install_required_system_dists | difference(mapkeeper_install_platform.system) }}"
  ansible.builtin.assert:
    that: missing | length == 0
    fail_msg: >-
      {{ inventory_hostname }}: {{ missing | join(', ') }} not installed for /usr/bin/python3; install the distro's
      package ({{ missing | map('lower') | map('regex_replace', '^', 'python3-') | join(' ') }}): mapkeeper uses the
      system's copy like the rest of ROS 2
    quiet: true

- name: Build mapkeeper's wheel (only when its source changed)
  ansible.builtin.command:
    argv:
      - "{{ mapkeeper_controller_python }}"
      - "{{ role_path }}/files/build_wheelhouse.py"
      - wheel
      - --source
      - "{{ mapkeeper_source }}"
      - --work
      - "{{ mapkeeper_work_dir }}"
      - --source-hash
      - "{{ mapkeeper_source_hash }}"
      - --epoch
      - "{{ mapkeeper_install_source_date_epoch }}"
  when: not (mapkeeper_work_dir ~ '/wheels/' ~ mapkeeper_source_hash ~ '.json') is file
  run_once: true  # one wheel for the whole play
  delegate_to: localhost
  check_mode: false
  changed_when: false  # controller-side cache; what changes on a robot is reported by the copies

- name: Download the dependency wheels of each robot platform (only platforms not downloaded yet)
  vars:
    wheel: "{{ lookup('ansible.builtin.file', mapkeeper_work_dir ~ '/wheels/' ~ mapkeeper_source_hash ~ '.json') | from_json }}"
  ansible.builtin.command:
    argv: >-
      {{ [mapkeeper_controller_python, role_path ~ '/files/build_wheelhouse.py', 'deps',
          '--wheel', wheel.wheel, '--work', mapkeeper_work_dir,
          '--key', item.key, '--machine', item.machine, '--python', item.python,
          '--manylinux', mapkeeper_install_manylinux]
         + (item.constraints | map('regex_replace', '^', '--constraint=') | list)
         + (item.system | map('regex_replace', '^', '--system=') | list) }}
  loop: "{{ ansible_play_hosts | map('extract', hostvars, 'mapkeeper_install_platform') | unique(attribute='key') }}"
  loop_control:
    label: "{{ item.key }}"
  when: not (mapkeeper_work_dir ~ '/wheelhouse/' ~ item.key ~ '.json') is file
  run_once: true  # one dependency tar per platform, for the whole play
  delegate_to: localhost
  check_mode: false
  changed_when: false

- name: Read this robot's wheelhouse
  ansible.builtin.set_fact:
    mapkeeper_install_wheel: "{{ lookup('ansible.builtin.file', mapkeeper_work_dir ~ '/wheels/' ~ mapkeeper_source_hash ~ '.json') | from_json }}"
    mapkeeper_install_deps: "{{ lookup('ansible.builtin.file', mapkeeper_work_dir ~ '/wheelhouse/' ~ mapkeeper_install_platform.key ~ '.json') | from_json }}"

- name: Install mapkeeper on the robot
  ansible.builtin.include_tasks: robot.yml
