---
# Deploy robots from their specs: render on the controller, install mapkeeper (offline wheelhouse),
# files and units; restart only what changed. `--check --diff` reports drift and changes nothing.
#   ansible-playbook deploy.yml [-l ROBOT]
- name: Deploy mapkeeper's files to the robots
  hosts: fleet
  gather_facts: false
  roles:
    - role: mapkeeper_deploy
