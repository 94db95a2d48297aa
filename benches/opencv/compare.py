#!/usr/bin/env python3
"""OpenCV's ArUco detector (and, with --apriltag, the AprilTag 3 C library)
on the frames `cargo bench --bench detect -- --recall N --out DIR` drew (ray
cast on the CPU, issue 20's hazards), scored as the bench scores tidemark:
recall by off-axis angle and by size (findable markers: all of the printed
square on the sensor, shortest side >= 12 px), corner RMSE (apart for
markers whose white saturates), false positives on the marker frames and on
the marker-free ones (`clean_*`), milliseconds a frame on one thread.

Corners are matched to the truth's in the cyclic order that fits best, and
the order found is reported: tidemark's are the dictionary's top-left,
top-right, bottom-right, bottom-left as printed.

Needs `pip install opencv-contrib-python-headless` (4.7 or later); for
--apriltag, Debian's libapriltag-dev and benches/apriltag/apriltag_bench.c
built (cc apriltag_bench.c -O2 -o apriltag_bench -lapriltag -lm).
Usage: benches/opencv/compare.py DIR [--apriltag BINARY]
"""
import glob
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

ANGLE_BINS = [0, 20, 40, 60, 80, 90]
SIZE_BINS = [12, 20, 40, 80, math.inf]
FAMILIES = {
    "aruco-original": cv2.aruco.DICT_ARUCO_ORIGINAL,
    "apriltag-36h11": cv2.aruco.DICT_APRILTAG_36h11,
}


def bin_of(bins, x):
    for k in range(len(bins) - 1):
        if x < bins[k + 1]:
            return k
    return len(bins) - 2


def score(who, family, frames, detections):
    """detections[png] = (ms, [(id, 4x2 corners)])."""
    by_angle = [[0, 0] for _ in ANGLE_BINS[:-1]]
    by_size = [[0, 0] for _ in SIZE_BINS[:-1]]
    squared, saturated, fp, fp_empty, times, shifts, empty = [], [], 0, 0, [], {}, 0
    for png in frames:
        truth = json.load(open(png[:-4] + ".json"))
        ms, found = detections[png]
        times.append(ms)
        if not truth:
            empty += 1
            fp_empty += len(found)
            continue
        hit = set()
        for i, c in found:
            t = next((m for m in truth if m["id"] == i), None)
            if t is None:
                fp += 1
                continue
            tc = np.array(t["corners"])
            best = min(range(4), key=lambda s: np.abs(np.roll(c, -s, 0) - tc).max())
            order = "turned"
            # A reversed order (counter-clockwise) fits too: try it.
            rev = c[::-1]
            best_rev = min(range(4), key=lambda s: np.abs(np.roll(rev, -s, 0) - tc).max())
            if np.abs(np.roll(rev, -best_rev, 0) - tc).max() < np.abs(np.roll(c, -best, 0) - tc).max():
                c, best, order = rev, best_rev, "reversed"
            e = np.linalg.norm(np.roll(c, -best, 0) - tc, axis=1)
            if e.max() >= 3.0:
                fp += 1
                continue
            hit.add(i)
            shifts[(order, best)] = shifts.get((order, best), 0) + 1
            if t["findable"]:
                (saturated if t["saturated"] else squared).extend((e ** 2).tolist())
        for m in truth:
            if not m["findable"]:
                continue
            a, s = bin_of(ANGLE_BINS, m["off_axis_deg"]), bin_of(SIZE_BINS, m["shortest_side_px"])
            by_angle[a][1] += 1
            by_size[s][1] += 1
            if m["id"] in hit:
                by_angle[a][0] += 1
                by_size[s][0] += 1
    f = sum(b[0] for b in by_angle)
    n = sum(b[1] for b in by_angle)
    rmse = math.sqrt(sum(squared) / max(1, len(squared)))
    rmse_sat = math.sqrt(sum(saturated) / max(1, len(saturated)))
    marked = sorted(t for t, png in zip(times, frames) if "clean_" not in png)
    print(f"{who} {family} on {len(frames) - empty} drawn frames: "
          f"recall {f / max(1, n):.3f} ({f}/{n}), corner RMSE {rmse:.3f} px "
          f"({rmse_sat:.3f} px on {len(saturated) // 4} saturated), false positives {fp}")
    for k, (a, b) in enumerate(by_angle):
        print(f"  {ANGLE_BINS[k]:>2}–{ANGLE_BINS[k + 1]:<2}° off axis: {a}/{b}")
    for k, (a, b) in enumerate(by_size):
        hi = "" if math.isinf(SIZE_BINS[k + 1]) else SIZE_BINS[k + 1]
        print(f"  {SIZE_BINS[k]:>3}–{hi:<3} px a side: {a}/{b}")
    print(f"  false positives on {empty} marker-free frames: {fp_empty}")
    print(f"  detection alone median {marked[len(marked) // 2]:.1f} ms a frame on the marker frames "
          f"(p10 {marked[len(marked) // 10]:.1f}, p90 {marked[len(marked) * 9 // 10]:.1f})")
    print("  corner order: its corner k is the truth's corner (k + shift) % 4 after the order "
          f"(turned, or reversed); seen {shifts}")


def frames_of(d, family):
    marked = sorted(glob.glob(f"{d}/{family}_*.png"))
    if not marked:
        sys.exit(f"{d}: no frames of {family} (run the bench with --out {d})")
    return marked + sorted(glob.glob(f"{d}/clean_*.png"))


def opencv(d):
    cv2.setNumThreads(1)
    for family, code in FAMILIES.items():
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(code), params)
        frames = frames_of(d, family)
        detections = {}
        for png in frames:
            image = cv2.imread(png, cv2.IMREAD_GRAYSCALE)
            start = time.perf_counter()
            corners, ids, _ = det.detectMarkers(image)
            ms = (time.perf_counter() - start) * 1e3
            found = [(int(i), c.reshape(4, 2)) for c, i in zip(corners, [] if ids is None else ids.flatten())]
            detections[png] = (ms, found)
        score(f"OpenCV {cv2.__version__}", family, frames, detections)


def apriltag(d, binary):
    frames = frames_of(d, "apriltag-36h11")
    with tempfile.TemporaryDirectory() as work:
        pgms = []
        for png in frames:
            pgm = os.path.join(work, os.path.basename(png)[:-4] + ".pgm")
            cv2.imwrite(pgm, cv2.imread(png, cv2.IMREAD_GRAYSCALE))
            pgms.append(pgm)
        out = subprocess.run([binary, *pgms], check=True, capture_output=True, text=True).stdout
    detections, current = {}, None
    by_name = {os.path.basename(p)[:-4]: p for p in frames}
    for line in out.splitlines():
        v = line.split()
        if len(v) == 2:
            current = by_name[os.path.basename(v[0])[:-4]]
            detections[current] = (float(v[1]), [])
        else:
            c = np.array([float(x) for x in v[1:]]).reshape(4, 2)
            detections[current][1].append((int(v[0]), c))
    score("AprilTag 3", "apriltag-36h11", frames, detections)


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) not in (1, 3) or (len(args) == 3 and args[1] != "--apriltag"):
        sys.exit(__doc__)
    opencv(args[0])
    if len(args) == 3:
        apriltag(args[0], args[2])
