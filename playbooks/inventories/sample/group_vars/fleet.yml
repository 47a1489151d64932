# Settings shared by the fleet (override per robot in host_vars).
# Where backups land on the controller: <backup_dir>/<UTC stamp>/<robot>/.
backup_dir: "{{ playbook_dir }}/../backups"
# The robots are Jetsons (aarch64, Ubuntu 22.04, Python 3.10): the wheelhouse is built for the
# architecture and Python each robot reports, with the robot's own distro numpy pinned.
