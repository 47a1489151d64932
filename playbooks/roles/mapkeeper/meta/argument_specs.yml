---
argument_specs:
  main:
    short_description: Render the play's robots on the controller and load each one's resolved spec into facts.
    description:
      - Renders every robot of the play in one controller process (`mapkeeper render`, only robots whose spec or
        mapkeeper changed) and reads the spec.resolved.json it writes, the validated spec with every default applied.
        Sets mapkeeper_resolved, mapkeeper_robot, mapkeeper_services, mapkeeper_maps, mapkeeper_names,
        mapkeeper_rendered and the on-robot paths (mapkeeper_on_robot, mapkeeper_prefix, mapkeeper_venv,
        mapkeeper_cli, mapkeeper_spec_on_robot) from it, so that no role re-derives a value the spec or render holds.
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
        description: Python on the controller that renders and builds the wheel (mapkeeper's dependencies installed).
      mapkeeper_work_dir:
        type: path
        description: Controller folder for rendered files and wheelhouses.
