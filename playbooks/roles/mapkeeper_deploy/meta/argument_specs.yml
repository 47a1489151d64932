---
argument_specs:
  main:
    short_description: Deploy one robot from its spec.
    description:
      - Renders the robot's files on the controller (`mapkeeper render`; Ansible never re-templates them), reads the
        robot in one call (mapkeeper_probe) and installs only what differs, where spec.resolved.json says each file
        goes - config and launch files into the workspace package, the scripts into ~/setup, the spec where the units
        read it, the units into systemd's folder after `systemd-analyze verify` - and mapkeeper itself from
        the controller's wheelhouse. A file there that mapkeeper did not write (no DO NOT EDIT header) is kept as a
        timestamped backup beside it and named in the play's output; every copy to such a place keeps a backup.
      - After a rebuild of the workspace package, every path the launch files open (spec.resolved.json
        launch_opens) must exist, or the play fails naming it before navigation restarts. Restarts only the services
        whose files changed. Held packages are never touched; the play fails if the held set changed.
    options:
      mapkeeper_deploy_colcon_build:
        type: bool
        default: true
        description: Run `colcon build --packages-select <package>` when config/ or launch/ changed.
      mapkeeper_deploy_started_services:
        type: list
        elements: str
        choices: [base, navigation, exploration, supervisor]
        default: [base, navigation, supervisor]
        description: Spec service roles (services.<role>) that are enabled and kept running.
