"""What Python costs over the Rust loop, and whether two missions in two
threads use two cores.

    python python/bench/bench_python.py [--repeat 3]

1. Per control tick, the projected two_hop mission (38 actions) run to its
   end by the Rust loop (`Mission.run()`) and stepped from Python one tick
   at a time (`Mission.step()`, which builds the state dict each tick):
   median µs per tick of each and the difference.
2. A manual hover mission of 1500 simulated s alone, and two of them in two
   threads at once: median wall time of each and the ratio (1.0: two cores
   fully used; 2.0: one core, the interpreter lock held).
"""

import argparse
import pathlib
import statistics
import threading
import time

import tidemark

SCENES = pathlib.Path(__file__).resolve().parents[2] / "scenes"


def per_tick(repeat):
    scene = tidemark.Scene.load(SCENES / "two_hop.ron")
    plan = tidemark.plan(scene)
    rust, python = [], []
    for _ in range(repeat):
        m = tidemark.Mission(scene, plan, localization="projected", seed=2)
        t = time.perf_counter()
        report = m.run()
        wall = time.perf_counter() - t
        ticks = round(report["simulated_time"] / 0.03)
        rust.append(wall / ticks * 1e6)

        m = tidemark.Mission(scene, plan, localization="projected", seed=2)
        steps = 0
        t = time.perf_counter()
        while not m.finished:
            m.step()
            steps += 1
        python.append((time.perf_counter() - t) / steps * 1e6)
    r, p = statistics.median(rust), statistics.median(python)
    print(f"two_hop projected, {ticks} ticks: Rust loop {r:.1f} µs/tick, "
          f"step() from Python {p:.1f} µs/tick, overhead {p - r:.1f} µs/tick ({p / r:.2f}×)")


def threads(repeat):
    scene = tidemark.Scene.load(SCENES / "hover_fusion.ron")

    def mission():
        return tidemark.Mission(scene, localization="projected", manual=True, time_limit=1500.0)

    one, two = [], []
    for _ in range(repeat):
        m = mission()
        t = time.perf_counter()
        m.run()
        one.append(time.perf_counter() - t)

        pair = [mission(), mission()]
        workers = [threading.Thread(target=x.run) for x in pair]
        t = time.perf_counter()
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        two.append(time.perf_counter() - t)
    a, b = statistics.median(one), statistics.median(two)
    print(f"hover 1500 s projected: one mission {a:.2f} s, two in two threads {b:.2f} s "
          f"({b / a:.2f}× the wall time of one)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    per_tick(args.repeat)
    threads(args.repeat)
