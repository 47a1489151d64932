---
argument_specs:
  main:
    short_description: Load the robot's spec (controller side) into facts.
    description:
      - Reads the spec named by mapkeeper_spec on the controller and sets mapkeeper_robot, mapkeeper_services,
        mapkeeper_maps and mapkeeper_spec_on_robot, so that no role ever re-derives a value the spec holds.
    options:
      mapkeeper_spec:
        type: path
        required: true
        description: The robot's spec on the controller (host_vars/<robot>.yml).
      mapkeeper_source:
        type: path
        description: The controller's mapkeeper checkout (render and wheel source).
      mapkeeper_controller_python:
        type: path
        description: Python on the controller that runs `python -m mapkeeper` and pip.
      mapkeeper_work_dir:
        type: path
        description: Controller folder for rendered files and wheelhouses.
      mapkeeper_prefix:
        type: path
        default: /opt/mapkeeper
        description: Install prefix on the robot.
      mapkeeper_venv:
        type: path
        description: mapkeeper's virtualenv on the robot.
      mapkeeper_cli:
        type: path
        description: The mapkeeper command on the robot.
      mapkeeper_spec_dir:
        type: path
        default: /etc/mapkeeper
        description: Folder of the installed spec on the robot (<robot.name>.yaml).
