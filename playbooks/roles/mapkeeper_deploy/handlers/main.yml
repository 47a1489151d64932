---
# Order matters: units are reloaded and the workspace rebuilt before anything restarts.
- name: Mapkeeper daemon-reload
  ansible.builtin.systemd_service:
    daemon_reload: true
  become: true

- name: Mapkeeper rebuild workspace
  ansible.builtin.shell:
    cmd: >-
      source /opt/ros/{{ mapkeeper_robot.ros_distro | default('humble') }}/setup.bash &&
      colcon build --packages-select {{ mapkeeper_robot.package | quote }}
    chdir: "{{ mapkeeper_robot.workspace }}"
    executable: /bin/bash
  become: true
  become_user: "{{ mapkeeper_robot.user }}"
  when: mapkeeper_deploy_colcon_build | bool
  changed_when: true

- name: Mapkeeper restart changed services
  ansible.builtin.systemd_service:
    name: "{{ item }}.service"
    state: restarted
  become: true
  loop: "{{ mapkeeper_deploy_restart }}"
