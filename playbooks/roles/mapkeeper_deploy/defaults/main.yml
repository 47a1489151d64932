---
# Rebuild the colcon workspace after config/ or launch/ changed (the seed's
# `colcon build --packages-select <package>`), so the installed share/ folder has the new files.
mapkeeper_deploy_colcon_build: true
# Units started and enabled by the deploy (the exploration unit is only installed: it runs on demand).
mapkeeper_deploy_started_services: [base, navigation, supervisor]
