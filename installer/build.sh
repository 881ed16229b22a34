#!/usr/bin/env bash
# Freeze the desktop application and the command line into one folder, then check the result.
#
#   bash installer/build.sh        → dist/sarco_gui/{sarco-gui,sarco,_internal/}
#
# 1. installs everything and the build extra (PyInstaller) into the project's virtual environment
#    (bash installer/setup.sh build: system libraries, .venv, the package);
# 2. runs PyInstaller on installer/sarco-gui.spec (work files in build/pyinstaller);
# 3. runs the frozen `sarco --version`, `sarco devices --check` and `sarco-gui --self-test` (every
#    simulated device through its transport, a short scan, the session read back), offscreen
#    and, where xvfb-run is installed, under X, from a copy of the bundle in a temporary folder
#    with an empty environment (no PYTHONPATH, no source tree to fall back on): what a missing
#    data file, library or Qt plugin would break;
# 4. prints the bundle's size and the time each step took.
#
# Exit status: 0 built and checked; 1 the set-up, the build or a check failed; 3 the build tool
# cannot run on this machine (not Linux; PyInstaller installed but unable to run for this Python
# or processor) — said in one line, never silent.
# SARCO_BUILD_SKIP_CHECK=1 skips step 3 (the bundle is then unchecked, and it says so).
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"
VENV=${SARCO_VENV:-$here/.venv}
DIST=$here/dist
BUNDLE=$DIST/sarco_gui
NICE=(nice -n "${SARCO_BUILD_NICE:-10}")  # a build takes both cores for minutes: stay polite

say() { echo "build: $*" >&2; }
die() { echo "build: error: $*" >&2; exit 1; }
cannot() { echo "build: cannot build here: $*" >&2; exit 3; }
now() { date +%s; }

case "$(uname -s)" in
  Linux) ;;
  *) cannot "this script builds the Linux bundle; on Windows follow installer/WINDOWS.md" ;;
esac

t0=$(now)
say "1/3 installing the build tools (bash installer/setup.sh build)"
bash installer/setup.sh build || die "the set-up failed (see above)"
"$VENV/bin/python" -m PyInstaller --version > /dev/null 2>&1 \
  || cannot "PyInstaller was installed into $VENV but does not run for $("$VENV/bin/python" --version 2>&1) on $(uname -m)"
t1=$(now)

say "2/3 freezing with PyInstaller $("$VENV/bin/python" -m PyInstaller --version) (a few minutes)"
rm -rf "$BUNDLE"
log=$here/build/pyinstaller.log
mkdir -p "$here/build"
if ! "${NICE[@]}" "$VENV/bin/python" -m PyInstaller --noconfirm --clean --log-level WARN \
    --distpath "$DIST" --workpath "$here/build/pyinstaller" installer/sarco-gui.spec \
    > "$log" 2>&1; then
  tail -n 40 "$log" >&2
  die "PyInstaller failed (the whole log: $log)"
fi
for exe in sarco-gui sarco; do
  [ -x "$BUNDLE/$exe" ] || die "PyInstaller made no $BUNDLE/$exe (log: $log)"
done
# beside the executables: the host set-up for the real scanner (udev rules, groups; run as
# `sudo bash installer/setup.sh hardware` in the bundle) and the engineer's page
mkdir -p "$BUNDLE/installer/udev"
cp installer/setup.sh "$BUNDLE/installer/"
cp installer/udev/99-sarco.rules "$BUNDLE/installer/udev/"
cp docs/installer.md "$BUNDLE/README.md"
t2=$(now)
size=$(du -sm "$BUNDLE" | cut -f1)
files=$(find "$BUNDLE" -type f | wc -l)
say "bundle: $BUNDLE, $size MB in $files files ($((t2 - t1)) s)"

if [ "${SARCO_BUILD_SKIP_CHECK:-0}" = 1 ]; then
  say "3/3 SKIPPED the frozen checks (SARCO_BUILD_SKIP_CHECK=1): the bundle is unchecked"
  exit 0
fi
say "3/3 checking the frozen bundle from a copy, in an empty environment"
tmp=$(mktemp -d "${TMPDIR:-/tmp}/sarco-bundle-check.XXXXXX")
checks=$(mktemp -d "${TMPDIR:-/tmp}/sarco-bundle-verdicts.XXXXXX")
trap 'rm -rf "$tmp" "$checks"' EXIT
cp -a "$BUNDLE" "$tmp/sarco_gui"
mkdir -p "$tmp/home"
# nothing of this shell's environment: no PYTHONPATH, no virtual environment, no display
clean=(env -i "HOME=$tmp/home" "PATH=/usr/bin:/bin" "TMPDIR=$tmp")
version=$(cd "$tmp" && "${clean[@]}" ./sarco_gui/sarco --version) \
  || die "the frozen 'sarco --version' failed"
say "frozen: $version"
devices=$(cd "$tmp" && "${clean[@]}" ./sarco_gui/sarco devices --check) \
  || { echo "$devices" >&2; die "the frozen 'sarco devices --check' failed"; }
say "frozen: sarco devices --check: $(grep -c " ok " <<< "$devices") devices ok"

# the self-test: offscreen as CI and a headless PC run it, then under X (Xvfb: the xcb platform
# plugin, OpenGL through Mesa, the 3D view) where xvfb-run is installed (setup.sh test installs it)
selftest() {  # $1: label; the rest: the command's prefix before ./sarco_gui/sarco-gui
  local label=$1 rc t before
  shift
  t=$(now)
  mapfile -t before < <(ls -A "$tmp")  # what is there already; the self-test must add nothing
  set +e
  (cd "$tmp" && "${NICE[@]}" "${clean[@]}" "$@" ./sarco_gui/sarco-gui --self-test \
    > "$checks/verdict" 2> "$checks/stderr")
  rc=$?
  set -e
  cat "$checks/verdict"
  # the verdict judged as the suite once judged the source tree's run: one PASS line, enough
  # frames, the block's thickness measured, nothing left in its temporary folder
  if ! "$VENV/bin/python" installer/check_selftest.py "$rc" "$checks/verdict" "$tmp" \
      "${before[@]}" >&2; then
    tail -n 40 "$checks/stderr" >&2
    local log_file
    log_file=$(find "$tmp/home" -name sarco.log 2>/dev/null | head -n 1)
    [ -n "$log_file" ] && tail -n 30 "$log_file" >&2
    die "the frozen self-test ($label) failed (exit status $rc)"
  fi
  say "frozen self-test ($label): passed in $(($(now) - t)) s"
}
t3=$(now)
selftest offscreen env QT_QPA_PLATFORM=offscreen
if command -v xvfb-run > /dev/null && command -v xauth > /dev/null; then
  selftest "X, under Xvfb" env QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1200x24"
else
  say "frozen self-test under X: skipped, no xvfb-run here (apt-get install xvfb xauth)"
fi
t4=$(now)
say "done: set-up $((t1 - t0)) s, PyInstaller $((t2 - t1)) s, self-test $((t4 - t3)) s; bundle $size MB in $files files: $BUNDLE"
