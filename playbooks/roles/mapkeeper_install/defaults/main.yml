---
# Distributions the robot's distro provides (apt: python3-numpy, python3-scipy, python3-yaml, python3-pil,
# python3-systemd). Those a robot has are used from the system (the venv sees them through
# --system-site-packages) and are pinned to the robot's version when the wheelhouse is resolved, so pip never
# replaces the distro's numpy, and a robot with python3-scipy gets no 38 MB scipy wheel.
mapkeeper_install_system_dists:
  - numpy
  - scipy
  - PyYAML
  - pillow
  - systemd-python
# Distributions that must come from the distro (never from a wheel).
mapkeeper_install_required_system_dists:
  - numpy
# manylinux policy of the robots' wheels (Ubuntu 22.04 has glibc 2.35; Debian 12 glibc 2.36).
mapkeeper_install_manylinux: manylinux2014
# Fixed wheel timestamps: the same source gives a byte-identical wheel, so an unchanged mapkeeper is not copied again.
mapkeeper_install_source_date_epoch: "315532800"
# What the robot's deploy probe read (mapkeeper_probe): platform, the wheels folder, the install stamp.
mapkeeper_install_probe: {}
