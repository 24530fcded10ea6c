#!/usr/bin/env bash
# The device check for a real accelerator: the test suites and a short bvh-report on one OpenCL device,
# then a summary (record it in the README's table of tested devices).
#   tests/device-check.sh "SPEC" [BUILD_DIR]     SPEC as for --device (see: build/bin/bvh-build --list-devices)
# Exit code: 0 when every step passed, 1 when one failed, 2 on a usage error.
set -uo pipefail
if [ $# -lt 1 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
  sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'
  exit 2
fi
spec=$1
build=${2:-build}
bin=$build/bin
if [ ! -x "$bin/bvh-build" ]; then
  echo "device-check: no $bin/bvh-build (build first: cmake -B build && cmake --build build -j2)" >&2
  exit 2
fi
export BVHKIT_DEVICE=$spec
out=$(mktemp -d "${TMPDIR:-/tmp}/bvhkit-device-check.XXXXXX")
echo "device-check: $spec (logs in $out)"
"$bin/bvh-build" --list-devices | tee "$out/devices.txt"
status=0
summary=()
step() {  # name, command...
  local name=$1
  shift
  local t0=$SECONDS
  if "$@" > "$out/$name.log" 2>&1; then
    summary+=("passed  $name ($((SECONDS - t0)) s)")
  else
    summary+=("FAILED  $name ($((SECONDS - t0)) s): see $out/$name.log")
    status=1
  fi
}
step select "$bin/bvh-build" grid:4 --device "$spec"
for suite in unit_tests scene_tests trace_tests stress_tests; do
  step "$suite" "$bin/$suite" --gtest_brief=1
done
step report "$bin/bvh-report" --quick --device "$spec" --out "$out/report"
echo
echo "device-check summary for $spec:"
for line in "${summary[@]}"; do echo "  $line"; done
for suite in unit_tests scene_tests trace_tests stress_tests; do
  if [ -f "$out/$suite.log" ]; then
    echo "  $suite: $(grep -E '^\[  PASSED  \]|^\[  FAILED  \] [0-9]+ test' "$out/$suite.log" | tr '\n' ' ')"
  fi
done
exit $status
