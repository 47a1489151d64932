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
    mapkeeper_install_platform:
      machine: "{{ probe.machine }}"
      python: "{{ probe.python }}"
      constraints: "{{ constraints }}"
      system: "{{ probe.system.keys() | list }}"
      key: >-
        {{ probe.machine }}-cp{{ probe.python | replace('.', '') }}-{{
        (constraints + [lookup('ansible.builtin.file', mapkeeper_source ~ '/pyproject.toml')]) | join('\n') | hash('sha1') | truncate(12, end='') }}

- name: Check that the distro provides what must not come from a wheel
  ansible.builtin.assert:
    that: item in mapkeeper_install_platform.system
    fail_msg: >-
      {{ inventory_hostname }}: {{ item }} is not installed for /usr/bin/python3; install the distro's package
      (python3-{{ item | lower }}) — mapkeeper uses the system's {{ item }} like the rest of ROS 2
    quiet: true
  loop: "{{ mapkeeper_install_required_system_dists }}"

- name: Build the wheel and the dependency wheelhouse of each robot platform
  ansible.builtin.command:
    argv: >-
      {{ [mapkeeper_controller_python, role_path ~ '/files/build_wheelhouse.py',
          '--source', mapkeeper_source, '--work', mapkeeper_work_dir,
          '--key', item.key, '--machine', item.machine, '--python', item.python,
          '--manylinux', mapkeeper_install_manylinux, '--epoch', mapkeeper_install_source_date_epoch]
         + (item.constraints | map('regex_replace', '^', '--constraint=') | list)
         + (item.system | map('regex_replace', '^', '--system=') | list) }}
  loop: "{{ ansible_play_hosts | map('extract', hostvars, 'mapkeeper_install_platform') | unique(attribute='key') }}"
  loop_control:
    label: "{{ item.key }}"
  register: mapkeeper_install_built
  run_once: true  # one mapkeeper wheel, one dependency tar per platform, for the whole play
  delegate_to: localhost
  check_mode: false
  changed_when: false  # controller-side cache; what changes on a robot is reported by the copies

- name: Pick this robot's wheelhouse
  vars:
    built: "{{ mapkeeper_install_built.results | selectattr('item.key', 'equalto', mapkeeper_install_platform.key) | first }}"
  ansible.builtin.set_fact:
    mapkeeper_install_wheelhouse: "{{ built.stdout | from_json }}"

- name: Install mapkeeper on the robot
  ansible.builtin.include_tasks: robot.yml
