---
- name: Check the restore's inputs before touching anything
  ansible.builtin.assert:
    that:
      - ansible_play_hosts | length == 1
      - (mapkeeper_maps_restore_version | length > 0) != (mapkeeper_maps_restore_backup | length > 0)
      - mapkeeper_maps_restore_version | length == 0 or mapkeeper_maps_restore_version is match('^[A-Za-z0-9_.:-]+$')
      - mapkeeper_maps_restore_backup | length == 0 or mapkeeper_maps_restore_backup is file
    fail_msg: >-
      restore_map.yml restores one robot at a time (-l ROBOT; this play has {{ ansible_play_hosts | length }}), from
      exactly one source: mapkeeper_maps_restore_version=STAMP (see `mapkeeper maps list`) or mapkeeper_maps_restore_backup=PATH to a
      bundle on the controller (version {{ mapkeeper_maps_restore_version | default('') | to_json }},
      backup {{ mapkeeper_maps_restore_backup | default('') | to_json }})
    quiet: true

- name: Check the bundle against the SHA256SUMS written with it
  when:
    - mapkeeper_maps_restore_backup | length > 0
    - (mapkeeper_maps_restore_backup | dirname ~ '/SHA256SUMS') is file
  vars:
    recorded: "{{ lookup('ansible.builtin.file', mapkeeper_maps_restore_backup | dirname ~ '/SHA256SUMS').split()[0] }}"
  block:
    - name: Checksum the bundle on the controller
      ansible.builtin.stat:
        path: "{{ mapkeeper_maps_restore_backup }}"
        checksum_algorithm: sha256
      register: mapkeeper_maps_restore_bundle_stat
      delegate_to: localhost

    - name: Refuse a bundle that no longer matches its checksum
      ansible.builtin.assert:
        that: mapkeeper_maps_restore_bundle_stat.stat.checksum == recorded
        fail_msg: "{{ mapkeeper_maps_restore_backup }}: sha256 {{ mapkeeper_maps_restore_bundle_stat.stat.checksum }} is not the recorded {{ recorded }}"
        quiet: true

- name: Ask before navigation stops
  ansible.builtin.pause:
    prompt: >-
      Restore {{ mapkeeper_maps_restore_version or mapkeeper_maps_restore_backup }} as the kept map of {{ inventory_hostname }}?
      Navigation stops until the restore is done. Type yes to go on
  register: mapkeeper_maps_restore_answer
  when: mapkeeper_maps_restore_confirm | bool

- name: Stop unless the answer was yes
  ansible.builtin.assert:
    that: mapkeeper_maps_restore_answer.user_input | default('') | trim == 'yes'
    fail_msg: "restore cancelled: nothing was changed on {{ inventory_hostname }}"
    quiet: true
  when: mapkeeper_maps_restore_confirm | bool

- name: Bring the bundle onto the robot (navigation still runs)
  when: mapkeeper_maps_restore_backup | length > 0
  become: true
  become_user: "{{ mapkeeper_robot.user }}"
  block:
    - name: Create the robot's staging folder
      ansible.builtin.file:
        path: "{{ mapkeeper_robot.home }}/.cache/mapkeeper"
        state: directory
        mode: "0700"

    - name: Copy the bundle onto the robot
      ansible.builtin.copy:
        src: "{{ mapkeeper_maps_restore_backup }}"
        dest: "{{ mapkeeper_robot.home }}/.cache/mapkeeper/restore.tar"
        mode: "0600"

- name: Restore with navigation stopped, and start it again whatever happens
  block:

    - name: Stop the supervisor and navigation (nothing may write the kept map meanwhile)
      ansible.builtin.systemd_service:
        name: "{{ item }}.service"
        state: stopped
      loop:
        - "{{ mapkeeper_services.supervisor }}"
        - "{{ mapkeeper_services.navigation }}"
      become: true

    - name: Restore the version from the robot's history
      ansible.builtin.command:
        argv: ["{{ mapkeeper_cli }}", maps, restore, --spec, "{{ mapkeeper_spec_on_robot }}", "{{ mapkeeper_maps_restore_version }}", --json]
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
      register: mapkeeper_maps_restore_result
      changed_when: mapkeeper_maps_restore_result.rc == 0
      when: mapkeeper_maps_restore_version | length > 0

    - name: Import the bundle (checked completely before the kept map changes)
      ansible.builtin.command:
        argv:
          - "{{ mapkeeper_cli }}"
          - maps
          - import
          - --spec
          - "{{ mapkeeper_spec_on_robot }}"
          - "{{ mapkeeper_robot.home }}/.cache/mapkeeper/restore.tar"
          - --replace
          - --json
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
      register: mapkeeper_maps_import_result
      changed_when: mapkeeper_maps_import_result.rc == 0
      when: mapkeeper_maps_restore_backup | length > 0

    - name: Verify the store against its manifests
      ansible.builtin.command:
        argv: ["{{ mapkeeper_cli }}", maps, verify, --spec, "{{ mapkeeper_spec_on_robot }}", --json]
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
      changed_when: false

  always:
    - name: Remove the copied bundle
      ansible.builtin.file:
        path: "{{ mapkeeper_robot.home }}/.cache/mapkeeper/restore.tar"
        state: absent
      become: true

    - name: Start navigation and the supervisor again
      ansible.builtin.systemd_service:
        name: "{{ item }}.service"
        state: started
      loop:
        - "{{ mapkeeper_services.navigation }}"
        - "{{ mapkeeper_services.supervisor }}"
      become: true
