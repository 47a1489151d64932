---
argument_specs:
  main:
    short_description: Deploy one robot from its spec.
    description:
      - Renders the robot's files on the controller (`mapkeeper render`; Ansible never re-templates them), installs
        mapkeeper from the controller's wheelhouse, copies config and launch files into the workspace package, the
        scripts into ~/setup, the spec to /etc/mapkeeper, and the units into /etc/systemd/system after
        `systemd-analyze verify`. Restarts only the services whose files changed. Held packages are never touched;
        the play fails if their count changed.
    options:
      mapkeeper_deploy_colcon_build:
        type: bool
        default: true
        description: Run `colcon build --packages-select <package>` when config/ or launch/ changed.
      mapkeeper_deploy_unit_staging:
        type: path
        default: /var/lib/mapkeeper/units
        description: Robot folder where the rendered units are staged for verification.
      mapkeeper_deploy_started_services:
        type: list
        elements: str
        choices: [base, navigation, exploration, supervisor]
        default: [base, navigation, supervisor]
        description: Spec service roles (services.<role>) that are enabled and kept running.
