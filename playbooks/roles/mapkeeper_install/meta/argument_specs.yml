---
argument_specs:
  main:
    short_description: Build a wheelhouse per robot platform on the controller and install mapkeeper from it.
    description:
      - The controller builds mapkeeper's wheel from its checkout and downloads binary wheels of the dependencies
        for each robot's machine and Python (pip download --platform), pinning the distributions the robot's
        distro already provides. The robot installs offline (pip --no-index --find-links) into a venv made with
        --system-site-packages, so the distro's numpy, scipy and python3-systemd are the ones used.
      - Nothing is built again while its inputs are unchanged (the wheel per source hash, the dependency wheels per
        platform), and nothing runs on a robot whose install stamp already names this wheel and platform.
    options:
      mapkeeper_install_probe:
        type: dict
        required: true
        description: >-
          What mapkeeper_probe read on the robot (platform with the distro's distributions, the wheels folder's
          hashes and listing, the install stamp, missing paths); the deploy role passes its probe.
      mapkeeper_install_system_dists:
        type: list
        elements: str
        description: Distributions used from the robot's distro when present.
      mapkeeper_install_required_system_dists:
        type: list
        elements: str
        description: Distributions the robot's distro must provide; the play fails naming the missing apt package.
      mapkeeper_install_manylinux:
        type: str
        default: manylinux2014
        description: manylinux policy the robots' glibc satisfies.
      mapkeeper_install_source_date_epoch:
        type: str
        default: "315532800"
        description: SOURCE_DATE_EPOCH for a reproducible mapkeeper wheel.
