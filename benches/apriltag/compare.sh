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
"$work/apriltag_bench" "$work/apriltag.pgm" > "$work/apriltag.txt"
# Corner error of each against the frame's truth (the sidecar's projected
# corners), matching corners by nearness (the libraries' corner orders
# differ).
python3 - "$work" <<'PY'
import math, sys
d = sys.argv[1]
def read(name):
    rows = {}
    for line in open(f"{d}/{name}"):
        v = line.split()
        rows[int(v[0])] = [(float(v[1 + 2 * i]), float(v[2 + 2 * i])) for i in range(4)]
    return rows
truth = read("truth.txt")
for who, name in (("tidemark", "tidemark.txt"), ("apriltag 3", "apriltag.txt")):
    found = read(name)
    errs = []
    for tid, corners in found.items():
        if tid not in truth:
            print(f"{who}: id {tid} is not in the frame")
            continue
        for c in corners:
            errs.append(min(math.dist(c, t) for t in truth[tid]) ** 2)
    rmse = math.sqrt(sum(errs) / len(errs)) if errs else float("nan")
    print(f"{who:10} found {len(found)}/{len(truth)}, corner RMSE {rmse:.3f} px against the truth")
PY
