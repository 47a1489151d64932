---
- name: Fix one stamp for the whole run
  ansible.builtin.set_fact:
    mapkeeper_maps_backup_stamp: "{{ now(utc=true, fmt='%Y%m%dT%H%M%SZ') }}"
  run_once: true

- name: Name the bundle's places
  ansible.builtin.set_fact:
    mapkeeper_maps_backup_remote: "{{ mapkeeper_robot.home }}/.cache/mapkeeper/backup-{{ mapkeeper_maps_backup_stamp }}.tar"
    mapkeeper_maps_backup_local: "{{ mapkeeper_maps_backup_dir }}/{{ mapkeeper_maps_backup_stamp }}/{{ inventory_hostname }}"

- name: Back up the store and bring the bundle home
  block:
    - name: Create the bundle's folder on the robot
      ansible.builtin.file:
        path: "{{ mapkeeper_maps_backup_remote | dirname }}"
        state: directory
        mode: "0700"
      become: true
      become_user: "{{ mapkeeper_robot.user }}"

    - name: Export the store (every version and its manifests)
      ansible.builtin.command:
        argv:
          - "{{ mapkeeper_cli }}"
          - maps
          - export
          - --spec
          - "{{ mapkeeper_spec_on_robot }}"
          - -o
          - "{{ mapkeeper_maps_backup_remote }}"
          - --json
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
      register: mapkeeper_maps_backup_export
      changed_when: false  # a temporary file, removed below; the store itself is only read

    - name: Checksum the bundle on the robot
      ansible.builtin.stat:
        path: "{{ mapkeeper_maps_backup_remote }}"
        checksum_algorithm: sha256
      register: mapkeeper_maps_backup_remote_stat

    - name: Create the dated folder on the controller
      ansible.builtin.file:
        path: "{{ mapkeeper_maps_backup_local }}"
        state: directory
        mode: "0755"
      delegate_to: localhost

    - name: Fetch the bundle
      ansible.builtin.fetch:
        src: "{{ mapkeeper_maps_backup_remote }}"
        dest: "{{ mapkeeper_maps_backup_local }}/maps.tar"
        flat: true
        validate_checksum: true

    - name: Checksum the copy on the controller
      ansible.builtin.stat:
        path: "{{ mapkeeper_maps_backup_local }}/maps.tar"
        checksum_algorithm: sha256
      register: mapkeeper_maps_backup_local_stat
      delegate_to: localhost

    - name: Check that the copy is the robot's bundle
      ansible.builtin.assert:
        that: mapkeeper_maps_backup_local_stat.stat.checksum == mapkeeper_maps_backup_remote_stat.stat.checksum
        fail_msg: "{{ inventory_hostname }}: the fetched bundle's sha256 differs from the robot's"
        quiet: true

    - name: Record the checksum and what the bundle holds
      ansible.builtin.copy:
        dest: "{{ mapkeeper_maps_backup_local }}/{{ item.name }}"
        content: "{{ item.content }}"
        mode: "0644"
      loop:
        - name: SHA256SUMS
          content: "{{ mapkeeper_maps_backup_local_stat.stat.checksum }}  maps.tar\n"
        - name: export.json
          content: >-
            {{ mapkeeper_maps_backup_export.stdout | from_json
               | combine({'robot': inventory_hostname, 'spec': mapkeeper_robot.name}) | to_nice_json }}
      loop_control:
        label: "{{ item.name }}"
      delegate_to: localhost

    - name: Write the bundle's report next to it (read without restoring, checked as maps import checks it)
      ansible.builtin.command:
        argv:
          - "{{ mapkeeper_controller_python }}"
          - -m
          - mapkeeper
          - maps
          - report
          - --spec
          - "{{ mapkeeper_spec }}"
          - --from-bundle
          - "{{ mapkeeper_maps_backup_local }}/maps.tar"
          - -o
          - "{{ mapkeeper_maps_backup_local }}/report.html"
      environment:
        PYTHONPATH: "{{ mapkeeper_source }}"  # the controller's checkout, as render_fleet.py imports it
        PYTHONDONTWRITEBYTECODE: "1"
      delegate_to: localhost
      changed_when: true  # a new file in the new dated folder

  always:
    - name: Remove the bundle from the robot
      ansible.builtin.file:
        path: "{{ mapkeeper_maps_backup_remote }}"
        state: absent
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
