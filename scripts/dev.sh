#!/usr/bin/env bash
# Developer entry point: the two commands of the README, and what CI runs.
#   bash scripts/dev.sh demo   set up, then render the seed robot's files from specs/rosorin.yaml
#   bash scripts/dev.sh test   set up (system packages too when root), then ruff, mypy and the whole test suite
#                              (without the real-ROS tests)
#   bash scripts/dev.sh ros    build or unpack the ROS 2 Humble prefix, then the real-ROS tests (tests/ros)
# Set-up is idempotent: the virtualenv (.venv) is reinstalled only when pyproject.toml changed, and
# made again when it is broken (a python without pip). Each step of a set-up prints one line.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=${MAPKEEPER_VENV:-$ROOT/.venv}
PY=${PYTHON:-python3}

# Packages the tests use: systemd-analyze (unit checks), systemd-nspawn + debootstrap (real systemd
# robots), sshd/ssh (Ansible over real SSH), shellcheck (generated scripts), the headers systemd-python
# builds against, zstd (cached robot root tree), python3-venv (Debian's python3 has no ensurepip
# without it, so `python3 -m venv` cannot install pip), chromium (the report's real-browser test).
SYSTEM_PACKAGES=(systemd systemd-container debootstrap shellcheck libsystemd-dev pkg-config gcc python3-dev
  python3-venv openssh-server openssh-client iproute2 zstd rsync ca-certificates chromium)

say() { echo "dev.sh: $*" >&2; }

# apt-get quietly; its chatter (debconf notes) is shown only when it fails.
apt_install() {
  local log rc=0
  log=$(mktemp)
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$@"; } \
    >"$log" 2>&1 || rc=$?
  if [ $rc != 0 ]; then
    cat "$log" >&2
    say "apt-get install $* failed (exit $rc)"
  fi
  rm -f "$log"
  return $rc
}

system_setup() {
  if [ "$(id -u)" != 0 ]; then
    say "not root: skipping system packages (${SYSTEM_PACKAGES[*]}); tests that need them skip"
    return 0
  fi
  local missing=() t0=$SECONDS
  for p in "${SYSTEM_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q " ok installed$" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    say "installing system packages: ${missing[*]}"
    apt_install "${missing[@]}"
    say "system packages installed ($((SECONDS - t0)) s)"
  fi
}

# Check that Python $1 (>= 3.10) can make a virtualenv with pip. Debian and Ubuntu keep ensurepip in
# python3-venv: as root it is installed here, otherwise say exactly what to install and stop.
check_python() {
  local py=$1 ver pkg
  if ! command -v "$py" >/dev/null; then
    say "$py not found: install Python >= 3.10 (Debian/Ubuntu: apt-get install python3 python3-venv) or set PYTHON"
    exit 1
  fi
  ver=$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
  if ! "$py" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
    say "$py is Python $ver; mapkeeper needs Python >= 3.10 (set PYTHON=/path/to/python3.10 or newer)"
    exit 1
  fi
  "$py" -c 'import ensurepip, venv' 2>/dev/null && return 0
  # The distro's package for this Python: python3-venv for the default python3, else python3.X-venv.
  pkg=python$ver-venv
  [ "$(/usr/bin/python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = "$ver" ] &&
    pkg=python3-venv
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "$py (Python $ver) has no ensurepip, so venv cannot install pip: installing $pkg"
    apt_install "$pkg" || exit 1
    "$py" -c 'import ensurepip, venv' 2>/dev/null && return 0
  fi
  say "$py (Python $ver) cannot create a virtualenv with pip: its ensurepip module is missing."
  say "install it and run this again:  sudo apt-get install $pkg   (or set PYTHON to another Python >= 3.10)"
  exit 1
}

# Make $2 a working virtualenv of Python $1. A folder left by a failed `python -m venv` (a python but
# no pip: Debian without python3-venv) or whose python no longer runs is removed and made again.
make_venv() {
  local py=$1 venv=$2
  if [ -e "$venv" ] && ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
    if [ ! -f "$venv/pyvenv.cfg" ] && [ -n "$(ls -A "$venv" 2>/dev/null)" ]; then
      say "$venv exists but is not a virtualenv: remove it or set MAPKEEPER_VENV to another folder"
      exit 1
    fi
    say "$venv is broken (no working python with pip, e.g. an earlier venv without ensurepip): making it again"
    check_python "$py"
    rm -rf "$venv"
  fi
  if [ ! -e "$venv" ]; then
    check_python "$py"
    say "creating $venv with $py (Python $("$py" -c 'import platform; print(platform.python_version())'))"
    "$py" -m venv "$venv"
    say "upgrading pip in $venv"
    "$venv/bin/python" -m pip install -q --upgrade pip
  fi
}

# systemd-python (optional) builds from source against libsystemd; without the headers (not root) it
# is skipped and the notify tests skip instead of failing the whole set-up. Retried once the headers
# exist; a build that failed is retried only by the next full set-up (not on every run).
systemd_python() {
  local log="$VENV/systemd-python.log"
  "$VENV/bin/python" -c 'import systemd.daemon' 2>/dev/null && return 0
  if [ "${1:-}" = quiet ] && [ -e "$log" ]; then return 0; fi
  if ! pkg-config --exists libsystemd 2>/dev/null || ! command -v gcc >/dev/null; then
    [ "${1:-}" = quiet ] ||
      say "systemd-python skipped: needs libsystemd-dev, pkg-config, gcc, python3-dev; the notify tests skip"
    return 0
  fi
  say "building systemd-python against libsystemd"
  if "$VENV/bin/python" -m pip install -q "systemd-python>=234" >"$log" 2>&1; then
    rm -f "$log"
  else
    say "systemd-python did not build (see $log); the notify tests skip"
  fi
}

# The virtualenv with mapkeeper (editable) and the extra $1 (test, or dev = test + linters). Set-up
# runs again only when pyproject.toml changed or a larger extra is asked for; the stamp is written
# last, so an interrupted set-up is redone.
python_setup() {
  local extra=$1 stamp="$VENV/.mapkeeper-stamp" want have t0=$SECONDS
  want=$(sha256sum <pyproject.toml | cut -c1-16)
  have=$(cat "$stamp" 2>/dev/null || true)
  if { [ "$have" = "$want $extra" ] || [ "$have" = "$want dev" ]; } && "$VENV/bin/python" -c 'import pip' 2>/dev/null; then
    systemd_python quiet
    return 0
  fi
  make_venv "$PY" "$VENV"
  say "installing mapkeeper (editable) with its [$extra] dependencies (the first time: 1-2 min)"
  "$VENV/bin/python" -m pip install -q -e ".[$extra]"
  systemd_python
  echo "$want $extra" >"$stamp"
  say "$VENV ready ($((SECONDS - t0)) s)"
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
    [ ${#names[@]} -gt 0 ] || names=(spec maps store supervisor bags report deploy)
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
    make_venv "$PY310" "$V310"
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
