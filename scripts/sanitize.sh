#!/usr/bin/env bash
# Builds the package and its gtests with AddressSanitizer and UndefinedBehaviorSanitizer, in a workspace of their
# own (.catkin_ws/sanitize, so the Release build stays as it is), and runs every gtest there. A report of either
# sanitizer fails the test that made it. Prints one line a test binary and exits non-zero if any failed.
# The first build takes about 20 minutes on 2 cores, the tests about 10; the rostests are left to `make test`.
#   scripts/sanitize.sh [TEST ...]     (default: every gtest)
set -eo pipefail
here=$(cd "$(dirname "$0")" && pwd)
source "$here/env.sh"
export VSC_WS="$VSC_ROOT/.catkin_ws/sanitize"
# Under AddressSanitizer Eigen no longer takes malloc's 16-byte alignment for granted and pairs its own aligned
# allocation with its own free, while PCL's libraries, built without the sanitizer, free with plain free(): an Eigen
# vector made on one side and freed on the other is then a bad free. The platform's malloc does align to 16 bytes.
# -Wno-maybe-uninitialized: GCC 12 warns inside libstdc++'s <regex> when the sanitizers instrument it.
export CXXFLAGS="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g1 -DEIGEN_MALLOC_ALREADY_ALIGNED=1 -Wno-maybe-uninitialized"
export LDFLAGS="-fsanitize=address,undefined"
"$here/build.sh" tests
source "$VSC_WS/devel/setup.bash"
bin="$VSC_WS/devel/lib/virtual_sensor_calibration"
tests=("$@")
if [ ${#tests[@]} -eq 0 ]; then
  for t in "$bin"/test_*; do
    case "$(basename "$t")" in *_ros) continue ;; esac  # the rostests need a master and launch files
    tests+=("$(basename "$t")")
  done
fi
# Leaks are left out: ROS's and PCL's libraries keep singletons to the end of the process. So are mismatches of
# malloc and operator delete: PCL's libraries are built as C++14, where PCL_MAKE_ALIGNED_OPERATOR_NEW gives its
# classes an operator new that calls malloc; in this package's C++17 the macro is empty (C++17's new aligns), so a
# PCL object made inside PCL and deleted here (pcl::SACSegmentation's model) goes to the global operator delete.
# glibc's two are one allocator; only the sanitizer tells them apart.
export ASAN_OPTIONS=detect_leaks=0:alloc_dealloc_mismatch=0:abort_on_error=0:halt_on_error=1
# The suppressions are defects of PCL's headers (scripts/sanitize.supp says which).
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:suppressions=$here/sanitize.supp
failed=0
mkdir -p "$VSC_WS/sanitize_logs"
for t in "${tests[@]}"; do
  log="$VSC_WS/sanitize_logs/$t.log"
  start=$(date +%s)
  if "$bin/$t" >"$log" 2>&1; then
    echo "ok    $t ($(( $(date +%s) - start )) s)"
  else
    echo "FAIL  $t ($(( $(date +%s) - start )) s): $(grep -m1 -E 'ERROR: AddressSanitizer|runtime error|FAILED' "$log" || tail -1 "$log")"
    failed=$((failed + 1))
  fi
done
echo "[sanitize] ${#tests[@]} test binaries, $failed failed (logs: $VSC_WS/sanitize_logs)"
[ "$failed" -eq 0 ]
