---
# Every step is decided from what the deploy's probe read (mapkeeper_install_probe): on a robot that already
# has this wheelhouse and this mapkeeper, nothing here runs.
- name: Name what this robot must have
  vars:
    wheels: "{{ mapkeeper_on_robot.wheels }}"
    stamp: "{{ mapkeeper_install_wheel.sha256 }} {{ mapkeeper_install_platform.key }}"
    on_robot: "{{ mapkeeper_install_probe.hashes[wheels] | default({}, true) }}"
  ansible.builtin.set_fact:
    mapkeeper_install_wheels: "{{ wheels }}"
    mapkeeper_install_stamp: "{{ stamp }}"
    mapkeeper_install_copy_deps: "{{ on_robot[mapkeeper_install_platform.key ~ '.tar'] | default('') != mapkeeper_install_deps.sha256 }}"
    mapkeeper_install_copy_wheel: "{{ on_robot[mapkeeper_install_wheel.wheel | basename] | default('') != mapkeeper_install_wheel.sha256 }}"
    mapkeeper_install_unpacked: "{{ mapkeeper_install_platform.key in (mapkeeper_install_probe.listing[wheels] | default([], true)) }}"
    mapkeeper_install_venv: "{{ (mapkeeper_venv ~ '/bin/python') not in mapkeeper_install_probe.missing }}"
    mapkeeper_install_needed: "{{ (mapkeeper_install_probe.read[mapkeeper_on_robot.install_stamp] | default('', true) | trim) != stamp }}"

- name: Copy the dependency wheels for this robot's platform
  ansible.builtin.copy:
    src: "{{ mapkeeper_install_deps.tar }}"
    dest: "{{ mapkeeper_install_wheels }}/{{ mapkeeper_install_platform.key }}.tar"
    owner: root
    group: root
    mode: "0644"
  become: true
  when: mapkeeper_install_copy_deps | bool

- name: Copy mapkeeper's wheel
  ansible.builtin.copy:
    src: "{{ mapkeeper_install_wheel.wheel }}"
    dest: "{{ mapkeeper_install_wheels }}/{{ mapkeeper_install_wheel.wheel | basename }}"
    owner: root
    group: root
    mode: "0644"
  become: true
  when: mapkeeper_install_copy_wheel | bool

- name: Install mapkeeper and its dependencies offline (unpack, venv, pip; only the steps still due)
  ansible.builtin.shell:
    cmd: |
      set -euo pipefail
      cd {{ mapkeeper_install_wheels | quote }}
      {% if mapkeeper_install_copy_deps or not mapkeeper_install_unpacked %}
      # the dependency wheels, unpacked into a new folder and renamed when complete
      rm -rf {{ key }}.tmp && mkdir {{ key }}.tmp && tar -xf {{ key }}.tar -C {{ key }}.tmp
      rm -rf {{ key }} && mv {{ key }}.tmp {{ key }}
      {% endif %}
      {% if not mapkeeper_install_venv %}
      # the distro's packages stay visible; pip runs from the distro's pip wheel, which python3-venv depends on
      # (ensurepip would first install pip into the venv: seconds of CPU for a tool the robot never runs itself)
      /usr/bin/python3 -m venv --without-pip --system-site-packages {{ mapkeeper_venv | quote }}
      {% endif %}
      {% if mapkeeper_install_needed %}
      py={{ mapkeeper_venv | quote }}/bin/python
      if "$py" -c 'import pip' 2>/dev/null; then runpip="-m pip"
      elif whl=$(ls /usr/share/python-wheels/pip-*.whl 2>/dev/null | sort -V | tail -n 1) && [ -n "$whl" ]; then runpip="$whl/pip"
      else "$py" -m ensurepip --default-pip >/dev/null; runpip="-m pip"
      fi
      pip() { "$py" $runpip "$@" --no-index --disable-pip-version-check --find-links . --find-links {{ key }}; }
      shopt -s nullglob
      deps=({{ key }}/*.whl)
      had=$("$py" -c 'import importlib.metadata as m; print(m.version("mapkeeper"))' 2>/dev/null || true)
      # --no-deps: the wheelhouse is the closure the controller resolved for this platform and these distro
      # versions, so pip's resolver has nothing left to decide
      if [ -z "$had" ]; then
        pip install --no-deps {{ wheel }} "${deps[@]}"
      else
        {% if old_key != mapkeeper_install_platform.key %}
        [ -z "${deps[*]:-}" ] || pip install --no-deps "${deps[@]}"
        {% endif %}
        # the same version number with other bytes counts as installed: put this wheel in place
        pip install --no-deps --force-reinstall {{ wheel }}
      fi
      printf '%s\n' {{ mapkeeper_install_stamp | quote }} > {{ mapkeeper_on_robot.install_stamp | quote }}
      {% endif %}
    executable: /bin/bash
  vars:
    key: "{{ mapkeeper_install_platform.key | quote }}"
    old_key: "{{ (mapkeeper_install_probe.read[mapkeeper_on_robot.install_stamp] | default('', true)).split()[1:] | join(' ') }}"
    wheel: "{{ mapkeeper_install_wheel.wheel | basename | quote }}"
  become: true
  when: mapkeeper_install_copy_deps or not mapkeeper_install_unpacked or not mapkeeper_install_venv or mapkeeper_install_needed
  changed_when: true

- name: Record whether mapkeeper changed on this robot
  ansible.builtin.set_fact:
    mapkeeper_install_changed: "{{ mapkeeper_install_needed | bool and not ansible_check_mode }}"
