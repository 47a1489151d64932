---
- name: Check that a mask was given
  ansible.builtin.assert:
    that:
      - mapkeeper_maps_keepout_mask | length > 0
      - mapkeeper_maps_keepout_mask is file
    fail_msg: "mapkeeper_maps_keepout_mask must name the mask's YAML on the controller (got {{ mapkeeper_maps_keepout_mask | to_json }})"
    quiet: true

- name: Read the mask's YAML
  ansible.builtin.set_fact:
    mapkeeper_maps_keepout_yaml: "{{ lookup('ansible.builtin.file', mapkeeper_maps_keepout_mask) | from_yaml }}"
    mapkeeper_maps_keepout_stage: "{{ mapkeeper_robot.home }}/.cache/mapkeeper/keepout"
    mapkeeper_maps_keepout_name: "{{ mapkeeper_names.keepout_stem }}"

- name: Name the installed image after the live map
  ansible.builtin.set_fact:
    mapkeeper_maps_keepout_image: "{{ mapkeeper_maps_keepout_name }}{{ mapkeeper_maps_keepout_yaml.image | splitext | last }}"

- name: Check and install the mask
  block:
    - name: Create the staging folder on the robot
      ansible.builtin.file:
        path: "{{ mapkeeper_maps_keepout_stage }}"
        state: directory
        mode: "0700"
      become: true
      become_user: "{{ mapkeeper_robot.user }}"

    - name: Stage the mask under the live map's name
      ansible.builtin.copy:
        src: "{{ item.src }}"
        dest: "{{ mapkeeper_maps_keepout_stage }}/{{ item.dest }}"
        mode: "0644"
      loop:
        - src: "{{ mapkeeper_maps_keepout_mask | dirname }}/{{ mapkeeper_maps_keepout_yaml.image }}"
          dest: "{{ mapkeeper_maps_keepout_image }}"
      become: true
      become_user: "{{ mapkeeper_robot.user }}"

    - name: Stage the mask's YAML naming its new image
      ansible.builtin.copy:
        content: >-
          {{ lookup('ansible.builtin.file', mapkeeper_maps_keepout_mask, rstrip=false)
             | regex_replace('(?m)^image:.*$', 'image: ' ~ mapkeeper_maps_keepout_image) }}
        dest: "{{ mapkeeper_maps_keepout_stage }}/{{ mapkeeper_names.keepout_mask }}"
        mode: "0644"
      become: true
      become_user: "{{ mapkeeper_robot.user }}"

    - name: Check the mask against the robot's current map
      ansible.builtin.command:
        argv:
          - "{{ mapkeeper_cli }}"
          - keepout
          - check
          - --same-lattice  # installed masks stay on the map's lattice, so `keepout fit` can carry them
          - "{{ mapkeeper_maps_keepout_stage }}/{{ mapkeeper_names.keepout_mask }}"
          - "{{ mapkeeper_maps.directory }}/{{ mapkeeper_names.live_yaml }}"
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
      changed_when: false
      register: mapkeeper_maps_keepout_check

    - name: Install the checked mask next to the live map
      ansible.builtin.copy:
        src: "{{ mapkeeper_maps_keepout_stage }}/{{ item }}"
        dest: "{{ mapkeeper_maps.directory }}/{{ item }}"
        remote_src: true
        mode: "0644"
      loop:
        - "{{ mapkeeper_maps_keepout_image }}"
        - "{{ mapkeeper_names.keepout_mask }}"
      become: true
      become_user: "{{ mapkeeper_robot.user }}"

    - name: Stamp the mask as made for the kept map's identity
      ansible.builtin.command:
        argv:
          - "{{ mapkeeper_cli }}"
          - maps
          - stamp
          - --spec
          - "{{ mapkeeper_spec_on_robot }}"
          - "{{ mapkeeper_maps.directory }}/{{ mapkeeper_names.keepout_mask }}"
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
      register: mapkeeper_maps_keepout_stamp
      changed_when: mapkeeper_maps_keepout_stamp.rc == 0
  always:
    - name: Remove the staging folder
      ansible.builtin.file:
        path: "{{ mapkeeper_maps_keepout_stage }}"
        state: absent
      become: true
      become_user: "{{ mapkeeper_robot.user }}"
