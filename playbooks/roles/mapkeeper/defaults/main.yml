---
# The controller's checkout of mapkeeper (render + wheel source) and where the playbooks stage files.
# Every on-robot path comes from the resolved spec render writes (mapkeeper/onrobot.py), never from here.
mapkeeper_source: "{{ playbook_dir | dirname }}"
mapkeeper_controller_python: "{{ ansible_playbook_python }}"
mapkeeper_work_dir: "{{ mapkeeper_source }}/.cache/playbooks"
