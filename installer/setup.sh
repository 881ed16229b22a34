#!/usr/bin/env bash
# sarco_gui set-up: one script behind the README's two commands.
#
#   bash installer/setup.sh app   [ARGS...]  install everything, then launch `sarco-gui --sim ARGS...`
#   bash installer/setup.sh test  [ARGS...]  install everything, then run the whole test suite (pytest ARGS...,
#                                            on every core: SARCO_TEST_WORKERS=N to choose)
#   bash installer/setup.sh install          install everything and stop
#   bash installer/setup.sh build            install everything and the build extra (PyInstaller), and stop:
#                                            what installer/build.sh runs before it freezes the bundle
#   bash installer/setup.sh hardware         as root (sudo): udev rules for the RealSense camera and the
#                                            USB-serial adapters, the user into dialout and plugdev,
#                                            ModemManager told to leave the serial ports alone
#
# "Everything" is: the Debian/Ubuntu system libraries that Qt, open3d and pyrealsense2 load at run
# time (apt-get, as root or through sudo), a virtual environment in .venv (override with SARCO_VENV),
# and this package with its test and benchmark extras (and the build extra, PyInstaller, in the build
# mode). Re-running is cheap: system packages that are present are not reinstalled and pip is
# skipped while pyproject.toml and the extras wanted are unchanged.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"
mode=${1:-}
[ $# -gt 0 ] && shift

die() { echo "setup: error: $*" >&2; exit 1; }
say() { echo "setup: $*" >&2; }

case "$mode" in
  app|test|install|build|hardware) ;;
  *) echo "usage: bash installer/setup.sh app|test|install|build|hardware [ARGS...]" >&2; exit 2 ;;
esac

# --- Host set-up for the real scanner (hardware) ------------------------------------------------
# Idempotent: each step says what it changed, or that it was already so. SARCO_HW_ROOT puts the
# rules under another root (tests: a temporary folder, with usermod/udevadm stubbed through PATH);
# SARCO_HW_USER names the account when not run through sudo.
hardware() {
  local root=${SARCO_HW_ROOT:-} user=${SARCO_HW_USER:-${SUDO_USER:-}} changed=0
  local rules_src="$here/installer/udev/99-sarco.rules" rules_dir="$root/etc/udev/rules.d"
  local rules="$rules_dir/99-sarco.rules"
  if [ -z "$root" ] && [ "$(id -u)" -ne 0 ]; then
    die "the hardware set-up changes the system: run it as root: sudo bash installer/setup.sh hardware"
  fi
  [ -n "$user" ] || die "which account runs the scanner? run through sudo from it, or set SARCO_HW_USER=name"
  id "$user" >/dev/null 2>&1 || die "no such user: $user"
  if [ -f "$rules" ] && cmp -s "$rules_src" "$rules"; then
    say "udev rules: already installed ($rules)"
  else
    local verb=installed
    [ -f "$rules" ] && verb=updated
    if ! { mkdir -p "$rules_dir" && cp "$rules_src" "$rules" && chmod 0644 "$rules"; }; then
      die "cannot write $rules"
    fi
    say "udev rules: $verb $rules (RealSense 8086 for plugdev; FTDI 0403, CP210x 10c4, CH340 1a86 for dialout, ignored by ModemManager, named /dev/sarco/usb-VID-PID-SERIAL)"
    changed=1
  fi
  local g
  for g in dialout plugdev; do
    if ! getent group "$g" >/dev/null 2>&1; then
      groupadd --system "$g" || die "cannot create the group $g"
      say "group $g: created"
    fi
    if id -nG "$user" | tr ' ' '\n' | grep -qx "$g"; then
      say "group $g: $user already a member"
    else
      usermod -aG "$g" "$user" || die "cannot add $user to $g"
      say "group $g: added $user (log out and in again for it to count)"
    fi
  done
  if [ "$changed" = 1 ]; then
    if command -v udevadm >/dev/null 2>&1 && udevadm control --reload-rules 2>/dev/null \
        && udevadm trigger --subsystem-match=tty --subsystem-match=usb 2>/dev/null; then
      say "udev: rules reloaded and applied to the attached devices"
    else
      say "udev: could not reload the rules now (no udev running, e.g. in a container): they apply at the next plug-in or boot"
    fi
  else
    say "udev: rules unchanged, nothing to reload"
  fi
  if command -v systemctl >/dev/null 2>&1 && systemctl is-active --quiet ModemManager 2>/dev/null; then
    say "ModemManager is running: the rules' ID_MM_DEVICE_IGNORE keeps it off the serial adapters"
  else
    say "ModemManager: not running (the rules keep it off the serial adapters if it is installed later)"
  fi
  say "next: plug the devices in and run: sarco devices --list"
}
if [ "$mode" = hardware ]; then
  hardware
  exit 0
fi
# the frozen bundle carries this script for its hardware mode alone (installer/build.sh)
[ -f pyproject.toml ] || die "no pyproject.toml in $here: this is the installed bundle's copy, \
where only 'hardware' works; the other modes install from a clone of the repository"

# --- Python -----------------------------------------------------------------------------------
PY=${PYTHON:-python3}
command -v "$PY" >/dev/null 2>&1 || die "python3 not found: install Python 3.11 (apt-get install -y python3 python3-venv)"
"$PY" - <<'EOF' || die "Python 3.11 or 3.12 is required (found $("$PY" --version 2>&1)); set PYTHON=/path/to/python3.11"
import sys
sys.exit(0 if (3, 11) <= sys.version_info[:2] <= (3, 12) else 1)
EOF

# --- System packages --------------------------------------------------------------------------
# Runtime: libusb for pyrealsense2 and open3d; GL/EGL, fontconfig, dbus, xkbcommon and the xcb set
# for Qt's xcb platform plugin. Test: Xvfb and Mesa for the OpenGL views (shellcheck comes
# from PyPI, with the test extras); Orthanc (a real PACS for the DICOM send tests), dicom3tools
# (dciodvfy, dcentvfy: the DICOM validator the export tests run), openssl (the TLS tests'
# certificates) and poppler-utils (pdftoppm, pdftotext: the PDF report's tests render it and
# read it back). Build: binutils (PyInstaller asks objdump which of the files it collects
# are shared libraries).
runtime_pkgs=(libusb-1.0-0 libgl1 libegl1 libglib2.0-0 libfontconfig1 libdbus-1-3 libxkbcommon0
  libxkbcommon-x11-0 libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1 libxcb-image0 libxcb-randr0
  libxcb-render-util0 libxcb-shape0 libxcb-shm0 libxcb-sync1 libxcb-xfixes0 libxcb-xkb1 libx11-xcb1)
test_pkgs=(xvfb xauth libgl1-mesa-dri orthanc dicom3tools openssl poppler-utils)
build_pkgs=(binutils)
if ! "$PY" -c "import ensurepip, venv" >/dev/null 2>&1; then
  runtime_pkgs+=(python3-venv)
fi
want=("${runtime_pkgs[@]}")
[ "$mode" = test ] && want+=("${test_pkgs[@]}")
[ "$mode" = build ] && want+=("${build_pkgs[@]}")

if command -v dpkg-query >/dev/null 2>&1; then
  missing=()
  for p in "${want[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" -eq 0 ]; then sudo_cmd=(); elif command -v sudo >/dev/null 2>&1; then sudo_cmd=(sudo); else
      die "missing system packages; as root run: apt-get install -y ${missing[*]}"
    fi
    say "installing system packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    "${sudo_cmd[@]}" apt-get update -qq >/dev/null || die "apt-get update failed; install by hand: apt-get install -y ${missing[*]}"
    "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null \
      || die "apt-get could not install: ${missing[*]}"
  fi
else
  say "not a Debian/Ubuntu system: make sure these (or your distribution's equivalents) are installed: ${want[*]}"
fi

# --- Virtual environment and the package --------------------------------------------------------
VENV=${SARCO_VENV:-$here/.venv}
if [ ! -x "$VENV/bin/python" ]; then
  say "creating virtual environment $VENV"
  "$PY" -m venv "$VENV" || die "could not create $VENV (on Debian: apt-get install -y python3-venv)"
fi
# The stamp holds pyproject.toml's digest and the extras installed with it ("DIGEST test,bench");
# the build extra is added only by the build mode, and stays while pyproject.toml is unchanged.
stamp="$VENV/.sarco-installed"
digest=$(sha256sum < pyproject.toml | cut -d' ' -f1)
extras="test,bench"
[ "$mode" = build ] && extras="test,bench,build"
had_digest='' had_extras=''
if [ -f "$stamp" ]; then read -r had_digest had_extras < "$stamp" || true; fi
if [ "$had_digest" = "$digest" ]; then  # what is installed stays installed: keep it counted
  for e in ${had_extras//,/ }; do
    case ",$extras," in *",$e,"*) ;; *) extras="$extras,$e" ;; esac
  done
fi
if [ "$had_digest" != "$digest" ] || [ "$had_extras" != "$extras" ]; then
  if [ "$had_digest" = "$digest" ]; then
    say "installing the extras $extras into $VENV (pyproject.toml unchanged: a few seconds)"
  else
    say "installing sarco_gui and its dependencies into $VENV (first time: about half a minute)"
  fi
  # uv (from PyPI) installs the same packages from the same index in about a tenth of pip's time
  # (measured: 6-10 s against 37 s); pip does it where uv cannot be had or fails, or where
  # SARCO_INSTALLER=pip asks for it (uv does not read pip.conf: a site index configured there
  # is pip's). pip's warnings about unreachable extra index locations are filtered out.
  quiet_pip() { "$VENV/bin/python" -m pip "$@" 2>&1 | { grep -v "^WARNING: Location" || true; } >&2; }
  installed=
  if [ "${SARCO_INSTALLER:-uv}" = uv ] && quiet_pip install -q uv; then
    if UV_PYTHON_DOWNLOADS=never "$VENV/bin/python" -m uv pip install -q \
        --python "$VENV/bin/python" -e ".[$extras]"; then
      installed=uv
    else
      say "uv could not install; trying pip"
    fi
  fi
  if [ -z "$installed" ]; then
    quiet_pip install -q --upgrade pip
    quiet_pip install -q -e ".[$extras]" || die "pip install failed (see above)"
  fi
  echo "$digest $extras" > "$stamp"
fi

case "$mode" in
  install)
    say "installed: $VENV/bin/sarco-gui and $VENV/bin/sarco" ;;
  build)
    say "installed, with PyInstaller: $VENV/bin/pyinstaller" ;;
  app)
    if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ] && [ -z "${QT_QPA_PLATFORM:-}" ]; then
      die "no display: run this from a desktop session, or under Xvfb: xvfb-run -a bash installer/setup.sh app"
    fi
    exec "$VENV/bin/sarco-gui" --sim "$@" ;;
  test)
    export QT_QPA_PLATFORM=${QT_QPA_PLATFORM:-offscreen}
    # The suite starts hundreds of Python processes (scan processes, the CLI, benchmarks): with
    # bytecode caching off (PYTHONDONTWRITEBYTECODE, set on some machines) each one compiles the
    # package again, 1.2 s apiece; compile it once, on both cores, and let them read it.
    unset PYTHONDONTWRITEBYTECODE
    # the tools installed above must be there: a DICOM test that cannot find Orthanc or
    # dciodvfy fails here instead of skipping (tests/orthanc.py)
    export SARCO_REQUIRE_DICOM_TOOLS=1
    "$VENV/bin/python" -m compileall -q -j 0 sarco_gui tests benchmarks >/dev/null
    # one worker per core, each test file on one worker (its session fixtures built once);
    # SARCO_TEST_WORKERS=0 runs everything in this process
    exec "$VENV/bin/python" -m pytest -n "${SARCO_TEST_WORKERS:-auto}" --dist loadfile \
      --no-loadscope-reorder "$@" ;;
esac
