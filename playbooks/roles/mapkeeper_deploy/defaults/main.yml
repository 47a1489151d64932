---
# Rebuild the colcon workspace after config/ or launch/ changed (the seed's
# `colcon build --packages-select <package>`), so the installed share/ folder has the new files.
mapkeeper_deploy_colcon_build: true
# Where the rendered units are staged on the robot, so each one is verified next to the others.
mapkeeper_deploy_unit_staging: /var/lib/mapkeeper/units
# Units started and enabled by the deploy (the exploration unit is only installed: it runs on demand).
mapkeeper_deploy_started_services: [base, navigation, supervisor]
