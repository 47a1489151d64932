---
- name: Copy the first map onto the robot (never over a file already there)
  ansible.builtin.copy:
    src: "{{ item }}"
    dest: "{{ mapkeeper_maps.directory }}/{{ item | basename }}"
    owner: "{{ mapkeeper_robot.user }}"
    group: "{{ mapkeeper_robot.user }}"
    mode: "0644"
    force: false
  loop: "{{ lookup('ansible.builtin.fileglob', mapkeeper_maps_first_map_dir ~ '/' ~ mapkeeper_maps.original ~ '.*', wantlist=True) | sort }}"
  loop_control:
    label: "{{ item | basename }}"
  when: mapkeeper_maps_first_map_dir | length > 0
  become: true

- name: Make the first map the kept graph (once; an existing kept graph is never overwritten)
  ansible.builtin.command:
    argv: ["{{ mapkeeper_cli }}", maps, install-first, --spec, "{{ mapkeeper_spec_on_robot }}"]
  become: true
  become_user: "{{ mapkeeper_robot.user }}"
  register: mapkeeper_maps_install_first
  changed_when: "'kept graph installed' in mapkeeper_maps_install_first.stdout"

- name: Show what install-first did
  ansible.builtin.debug:
    msg: "{{ mapkeeper_maps_install_first.stdout_lines | last | default('') }}"
