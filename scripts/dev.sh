#!/usr/bin/env bash
# Developer entry point: the two commands of the README, and what CI runs.
#   bash scripts/dev.sh demo   set up, then render the seed robot's files from specs/rosorin.yaml
#   bash scripts/dev.sh test   set up (system packages too when root), then ruff, mypy and the whole test suite
#                              (without the real-ROS tests)
#   bash scripts/dev.sh ros    build or unpack the ROS 2 Humble prefix, then the real-ROS tests (tests/ros)
# Set-up is idempotent: the virtualenv (.venv) is reinstalled only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=${MAPKEEPER_VENV:-$ROOT/.venv}
PY=${PYTHON:-python3}

# Packages the tests use: systemd-analyze (unit checks), systemd-nspawn + debootstrap (real systemd
# robots), sshd/ssh (Ansible over real SSH), shellcheck (generated scripts), the headers systemd-python
# builds against, zstd (cached robot root tree).
SYSTEM_PACKAGES=(systemd systemd-container debootstrap shellcheck libsystemd-dev pkg-config gcc python3-dev
  openssh-server openssh-client iproute2 zstd rsync ca-certificates)

system_setup() {
  if [ "$(id -u)" != 0 ]; then
    echo "dev.sh: not root: skipping system packages (${SYSTEM_PACKAGES[*]}); tests that need them skip" >&2
    return 0
  fi
  local missing=()
  for p in "${SYSTEM_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "dev.sh: installing ${missing[*]}" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
}

python_setup() {
  local stamp="$VENV/.mapkeeper-stamp" want
  want=$(cat pyproject.toml | sha256sum | cut -c1-16)
  if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
  fi
  if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q -e ".[$1]"
    # systemd-python builds from source against libsystemd; without the headers (not root) the
    # notify tests skip instead of failing the whole set-up.
    "$VENV/bin/python" -m pip install -q "systemd-python>=234" \
      || echo "dev.sh: systemd-python not installed (needs libsystemd-dev, pkg-config, gcc)" >&2
    echo "$want" >"$stamp"
  fi
}

case "${1:-}" in
  demo)
    python_setup test
    "$VENV/bin/mapkeeper" validate specs/rosorin.yaml
    "$VENV/bin/mapkeeper" render specs/rosorin.yaml --out out/rosorin
    # the bundled example room (maps/): its statistics and whether its keepout mask fits it
    "$VENV/bin/mapkeeper" map info maps/example_room.yaml
    "$VENV/bin/mapkeeper" keepout check maps/example_room_keepout.yaml maps/example_room.yaml
    ;;
  test)
    system_setup
    python_setup dev
    "$VENV/bin/ruff" check .
    "$VENV/bin/ruff" format --check .
    "$VENV/bin/mypy"
    shift
    # The real-ROS tests (marker ros) need Debian's python with the prefix sourced: their own stage,
    # bash scripts/dev.sh ros (a -m given here replaces this one).
    "$VENV/bin/python" -m pytest -m "not ros" "$@"
    ;;
  ros)
    # The real ROS 2 Humble stage (tests/ros, marker ros; tests/ros/README.md): build or unpack the
    # prefix (scripts/ros/rosbuild.py, cached under /var/cache/mapkeeper-ros), then run the ros tests
    # under Debian's python (rclpy's C extension is built for it) in a venv that sees Debian's packages
    # and has mapkeeper installed editable, with the prefix sourced.
    shift
    ci=false
    [ "${CI:-}" = true ] && ci=true
    ROS_PREFIX=${MAPKEEPER_ROS_PREFIX:-/opt/ros/humble}
    if [ "$(id -u)" = 0 ]; then
      if ! /usr/bin/python3 scripts/ros/rosbuild.py ensure; then
        $ci && { echo "dev.sh ros: the ROS 2 prefix could not be built or unpacked" >&2; exit 1; }
        echo "dev.sh ros: no usable ROS 2 prefix: the ros tests will skip" >&2
      fi
    elif ! /usr/bin/python3 scripts/ros/rosbuild.py check >/dev/null 2>&1; then
      echo "dev.sh ros: not root and no built prefix at $ROS_PREFIX: the ros tests will skip" >&2
    fi
    RVENV=${MAPKEEPER_ROS_VENV:-$ROOT/.cache/venv-ros}
    if [ ! -x /usr/bin/python3 ]; then
      $ci && { echo "dev.sh ros: no /usr/bin/python3" >&2; exit 1; }
      echo "dev.sh ros: no /usr/bin/python3 (Debian's python, which rclpy is built for): skipped" >&2
      exit 0
    fi
    rwant=$( (cat pyproject.toml; /usr/bin/python3 -V) | sha256sum | cut -c1-16)
    if [ "$(cat "$RVENV/.mapkeeper-stamp" 2>/dev/null)" != "$rwant" ]; then
      rm -rf "$RVENV"
      /usr/bin/python3 -m venv --system-site-packages "$RVENV"
      # rosidl's generated C extensions are built against Debian's numpy: keep exactly that one (a
      # numpy 2 from PyPI would not load them)
      np=$(/usr/bin/python3 -c 'import numpy; print(numpy.__version__)' 2>/dev/null || true)
      if [ -n "$np" ]; then echo "numpy==$np" >"$RVENV/constraints.txt"; else : >"$RVENV/constraints.txt"; fi
      "$RVENV/bin/python" -m pip install -q -c "$RVENV/constraints.txt" -e ".[test]"
      echo "$rwant" >"$RVENV/.mapkeeper-stamp"
    fi
    if [ -f "$ROS_PREFIX/setup.bash" ]; then
      set +u
      # shellcheck disable=SC1091
      source "$ROS_PREFIX/setup.bash"
      set -u
    fi
    # pytest options alone: run tests/ros (a path given picks its own tests)
    case " $* " in *" tests"*) ;; *) set -- "$@" tests/ros ;; esac
    # the prefix's launch_testing registers pytest plugins written for pytest < 7 (hookimpl `path`)
    "$RVENV/bin/python" -m pytest -p no:launch_testing -p no:launch_ros -m ros "$@"
    ;;
  bench)
    # Each benchmark prints its figures and ratios against a baseline measured in the same run.
    python_setup dev
    shift
    names=("$@")
    [ ${#names[@]} -gt 0 ] || names=(spec maps store supervisor bags deploy)
    rc=0
    for n in "${names[@]}"; do
      echo "== bench_$n"
      "$VENV/bin/python" -m "bench.bench_$n" || rc=1
    done
    exit $rc
    ;;
  compat)
    # The robots run Ubuntu 22.04: Python 3.10 with the distro's numpy 1.21.5, scipy 1.8.0 and
    # Pillow 9.0.1. Run the robot-side tests (spec, render, maps, store, components) on exactly that.
    PY310=${PYTHON310:-}
    for cand in /usr/bin/python3.10 "$HOME"/.pyenv/versions/3.10*/bin/python python3.10; do
      [ -n "$PY310" ] && break
      "$cand" -c 'import sys; assert sys.version_info[:2] == (3, 10)' 2>/dev/null && PY310=$cand
    done
    if [ -z "$PY310" ]; then
      if [ "${CI:-}" = true ]; then echo "dev.sh compat: no Python 3.10 found" >&2; exit 1; fi
      echo "dev.sh compat: no Python 3.10 found; skipped" >&2
      exit 0
    fi
    V310=${MAPKEEPER_VENV310:-$ROOT/.venv310}
    [ -x "$V310/bin/python" ] || "$PY310" -m venv "$V310"
    "$V310/bin/python" -m pip install -q "numpy==1.21.5" "scipy==1.8.0" "pillow==9.0.1" "pyyaml>=6" \
      "pydantic>=2.5,<3" "jinja2>=3.0" "rich>=12" "systemd-python>=234" jsonschema pytest pytest-timeout hypothesis
    "$V310/bin/python" -m pip install -q --no-deps -e .
    shift
    "$V310/bin/python" -m pytest -q tests/schema tests/render tests/maps tests/store tests/components tests/test_cli.py "$@"
    ;;
  *)
    echo "usage: bash scripts/dev.sh demo|test|ros|compat [pytest args] | bench [NAME...]" >&2
    exit 2
    ;;
esac
