#!/usr/bin/env bash
# tidemark's detector against the AprilTag 3 C library on the same rendered
# AprilTag 36h11 frame (1440x1080, three tags, default sensor noise), both
# on one thread. Needs Debian's libapriltag-dev (sudo apt-get install -y
# libapriltag-dev).
set -euo pipefail
cd "$(dirname "$0")/../.."
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cc benches/apriltag/apriltag_bench.c -O2 -o "$work/apriltag_bench" -lapriltag -lm
cargo bench --bench detect -- --pgm "$work"
"$work/apriltag_bench" "$work/apriltag.pgm"
