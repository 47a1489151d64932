---
- name: Tell the caller which entry point to use
  ansible.builtin.fail:
    msg: "mapkeeper_maps has no main tasks: include it with tasks_from install_first, backup, restore or keepout"
