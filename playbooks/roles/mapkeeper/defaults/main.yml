---
# The controller's checkout of mapkeeper (render + wheel source) and where the playbooks stage files.
mapkeeper_source: "{{ playbook_dir | dirname }}"
mapkeeper_controller_python: "{{ ansible_playbook_python }}"
mapkeeper_work_dir: "{{ mapkeeper_source }}/.cache/playbooks"
# On-robot conventions shared with the rendered units (CONTRACTS.md).
mapkeeper_prefix: /opt/mapkeeper
mapkeeper_venv: "{{ mapkeeper_prefix }}/venv"
mapkeeper_cli: "{{ mapkeeper_venv }}/bin/mapkeeper"
mapkeeper_spec_dir: /etc/mapkeeper
