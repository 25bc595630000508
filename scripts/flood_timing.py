#!/usr/bin/env python3
"""Timing figures of the MAVLink flood while hovering at real time (a measurement, not a test).

    cargo build --release -p sitl -p autopilot
    AIRBALL_BIN_DIR=$PWD/target/release .venv/bin/python scripts/flood_timing.py [--runs N]

Flies the flight of `tests/test_flood.py` (`tests/harness/floodcard.py`: take-off, hover at
`--speed-factor 1`, 10 s undisturbed, then 500,000 datagrams per port at up to 50,000/s on the
GCS and the API port) and prints what the test only prints: the autopilot loop thread's CPU per
4 ms tick during the flood (/proc/<pid>/task/<pid>/schedstat), its deadline misses (`DL_MISS`)
against the bound the machine explains (undisturbed misses + 5 + the extra run-queue wait
divided by the idle part of a period), the longest link poll and the achieved flood rate.

Verdict per run: CPU per tick ≤ 1 ms (a quarter of the period) and the misses within the
bound. Exit status 0 when every run met both, 1 otherwise. The figures depend on the machine
and its load (quote them with the CPU model and what else ran); this is why they live here and
not in the test suite. `--json FILE` writes every run's figures.
"""
import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from harness import floodcard  # noqa: E402
from harness.stack import Stack, lease_instance  # noqa: E402
from harness.vehicle import Truth, Vehicle  # noqa: E402

CPU_PER_TICK_MAX_S = floodcard.PERIOD_S / 4


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def one_run(rate, count, log_dir):
    lease = lease_instance()
    stack = Stack(lease.ports, log_dir, speed_factor="1", lease=lease)
    try:
        stack.start()
        v = Vehicle(stack.ports.api_remote)
        g = Vehicle(stack.ports.gcs_remote)
        truth = Truth(stack.ports.truth_udp)
        try:
            v.wait_heartbeat(timeout=30)
            g.wait_heartbeat(timeout=30)
            return floodcard.fly_flood(stack, v, g, truth, rate, count)
        finally:
            truth.close()
            g.close()
            v.close()
    finally:
        stack.stop()
        lease.release()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--rate", type=float, default=50_000.0, help="datagrams/s per port, at most")
    ap.add_argument("--count", type=int, default=500_000, help="datagrams per port")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    if a.runs < 1 or a.rate <= 0 or a.count < 1:
        ap.error("--runs, --rate and --count must be positive")
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results, ok_all = [], True
    for k in range(a.runs):
        with tempfile.TemporaryDirectory(prefix="airball-flood-") as d:
            t0 = time.monotonic()
            run = one_run(a.rate, a.count, Path(d))
            wall = time.monotonic() - t0
        misses, allowed, explained, extra_wait = run.deadline_bound()
        cpu_ok = run.cpu_per_tick_s <= CPU_PER_TICK_MAX_S
        miss_ok = run.miss[2] is not None and misses <= allowed
        ok_all &= cpu_ok and miss_ok
        print(f"\n== run {k + 1}/{a.runs} ({wall:.0f} s wall) ==")
        print(floodcard.report(run))
        print(f"verdict: CPU per tick {1000 * run.cpu_per_tick_s:.3f} ms "
              f"{'≤' if cpu_ok else '>'} {1000 * CPU_PER_TICK_MAX_S:.1f} ms; deadline misses "
              f"{misses} {'≤' if miss_ok else '>'} bound {allowed} → "
              f"{'PASS' if cpu_ok and miss_ok else 'FAIL'}")
        results.append({
            "cpu_per_tick_ms": 1000 * run.cpu_per_tick_s, "deadline_misses": misses,
            "deadline_bound": allowed, "explained": explained, "extra_wait_s": extra_wait,
            "undisturbed_misses": (run.miss[1] - run.miss[0])
            if None not in run.miss[:2] else None,
            "poll_max_us": list(run.poll_max_us), "flood": run.flood,
            "rate_total": run.total_rate, "flood_sim_s": run.sim_span_s,
            "hover_dev_mm": [1000 * run.ref_dev_m, 1000 * run.flood_dev_m],
            "kernel_drops": run.drops, "pinned": run.pinned, "pass": cpu_ok and miss_ok,
        })
    if a.json:
        a.json.write_text(json.dumps({"cpu": cpu_model(), "runs": results}, indent=2))
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
