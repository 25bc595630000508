"""The flood flight shared by `tests/test_flood.py` (functional verdict) and
`scripts/flood_timing.py` (timing figures): hover at real time, an undisturbed reference window,
then `harness/flood.py` as a separate process sends a fixed number of datagrams to the GCS and
the API port, paced to a rate it reaches if the machine lets it.

Every figure is measured here; what is *asserted* is the caller's choice. The test asserts only
what does not depend on how fast this machine is today (the hover held on ground truth, the
datagrams all sent and counted, heartbeats in vehicle time, the vehicle answering afterwards);
CPU per tick, deadline misses and the achieved flood rate depend on the cores' load and the
hypervisor, so they are printed by both and judged only by the timing script.
"""
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from harness import gcs
from harness import signing as sg

FLOODER = Path(__file__).resolve().parent / "flood.py"
PERIOD_S = 0.004
TICKS_PER_S = 250
# Deadline misses a 10 s flood may add beyond the undisturbed window and the explained ones
# (scripts/flood_timing.py's verdict).
DEADLINE_SLACK = 5
# Wall-clock guards: only against a hang (a dead flooder or vehicle); a passing run on a loaded
# machine takes as long as it takes within them.
TRACK_GUARD_S = 300.0
DL_MISS_GUARD_S = 60.0


def track(v, truth, health, done, guard_s=TRACK_GUARD_S, beats_after_s=None):
    """Sample ground truth and the vehicle's messages until `done()` (or the hang guard).
    Returns ([(t_us, n, e, d)], [vehicle time of each HEARTBEAT [s]])."""
    samples, beats = [], []
    end = time.monotonic() + guard_s
    while time.monotonic() < end and not done():
        m = v.recv(timeout=0.02)
        if m is not None:
            health.note(m)
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                beats.append(v.sim_time_s())
        if truth.pump() and truth.odometry is not None:
            o = truth.odometry
            if not samples or o.time_usec > samples[-1][0]:
                samples.append((o.time_usec, o.x, o.y, o.z))
    return samples, beats


def sim_elapsed(v, seconds):
    """A `done` for `track`: `seconds` of vehicle time from now."""
    end = v.sim_time_s() + seconds
    return lambda: v.sim_time_s() >= end


def sched(pid):
    """(CPU time, run-queue wait) of the autopilot's main thread, which runs the control loop
    [s] (/proc/<pid>/task/<pid>/schedstat): the wait is time it was runnable but not running,
    i.e. what the rest of the machine took from it."""
    try:
        run_ns, wait_ns, _ = open(f"/proc/{pid}/task/{pid}/schedstat").read().split()
        return int(run_ns) * 1e-9, int(wait_ns) * 1e-9
    except (OSError, ValueError):
        return 0.0, 0.0


def mean_position(samples):
    n = len(samples)
    return tuple(sum(p[i] for p in samples) / n for i in (1, 2, 3))


def max_deviation(samples, ref):
    return max(math.dist(p[1:], ref) for p in samples)


def dl_miss(health):
    """A fresh DL_MISS report (the next one after now), None if none comes within the guard."""
    health.values.pop("DL_MISS", None)
    return health.wait("DL_MISS", lambda n: True, timeout=DL_MISS_GUARD_S)


@dataclass
class FloodRun:
    """What one flood flight measured."""
    count_per_port: int
    flood: dict = field(default_factory=dict)       # the flooder's JSON result
    ref_track: list = field(default_factory=list)
    flood_track: list = field(default_factory=list)
    beats: list = field(default_factory=list)
    sim_span_s: float = 0.0
    ref_sim_s: float = 0.0
    sched: tuple = ()                               # (s0, s1, s2, s3) of `sched`
    miss: tuple = ()                                # DL_MISS before/after ref, after flood
    poll_max_us: tuple = (0, 0)                     # POLL_MAX undisturbed, during the flood
    drops: dict = field(default_factory=dict)       # kernel drops per vehicle port
    pinned: bool = False

    @property
    def ref(self):
        return mean_position(self.ref_track)

    @property
    def ref_dev_m(self):
        return max_deviation(self.ref_track, self.ref)

    @property
    def flood_dev_m(self):
        return max_deviation(self.flood_track, self.ref)

    @property
    def total_rate(self):
        return sum(self.flood.get("rate_per_port", [0]))

    @property
    def cpu_per_tick_s(self):
        """Loop-thread CPU per control tick during the flood [s] (per vehicle-time tick)."""
        s2, s3 = self.sched[2], self.sched[3]
        return (s3[0] - s2[0]) / max(1.0, self.sim_span_s * TICKS_PER_S)

    def deadline_bound(self):
        """(misses during the flood, allowed, explained, extra run-queue wait [s]) — the
        timing script's verdict: undisturbed misses + slack + every extra second the loop waited
        for a CPU can delay at most 1 / (period − CPU per tick) ticks."""
        s0, s1, s2, s3 = self.sched
        m0, m1, m2 = (x if x is not None else 0 for x in self.miss)
        extra_wait = max(0.0, (s3[1] - s2[1]) - (s1[1] - s0[1]))
        explained = int(extra_wait / max(1e-6, PERIOD_S - self.cpu_per_tick_s))
        # Scale the undisturbed window's misses to the flood's length.
        base = (m1 - m0) * self.sim_span_s / max(1e-6, self.ref_sim_s)
        return m2 - m1, int(math.ceil(base)) + DEADLINE_SLACK + explained, explained, extra_wait


def fly_flood(stack, v, g, truth, rate, count_per_port, ref_s=10.0):
    """Take off, hold, measure `ref_s` s (vehicle time) undisturbed, then the flood of
    `count_per_port` datagrams per port at up to `rate` per port and second. Returns a
    FloodRun; `v`/`g` are the API/GCS-link Vehicles, `truth` the truth stream."""
    sysid = 1 + stack.ports.instance
    run = FloodRun(count_per_port=count_per_port)
    health, ghealth = sg.Health(v), sg.Health(g)
    run.health, run.ghealth = health, ghealth
    gcs.takeoff_to_hover(v, truth, settle_s=2.0)
    assert v.wait_mode("HOLD", timeout=30)

    pid = stack.autopilot.popen.pid
    miss0 = dl_miss(health)
    health.maxima.clear()
    s0 = sched(pid)
    sim_ref0 = v.sim_time_s()
    run.ref_track, _ = track(v, truth, health, sim_elapsed(v, ref_s))
    run.ref_sim_s = v.sim_time_s() - sim_ref0
    s1 = sched(pid)
    miss1 = dl_miss(health)
    ref_poll_max = health.maxima.get("POLL_MAX", 0)
    health.maxima.clear()

    cpus = sorted(os.sched_getaffinity(0))
    run.pinned = os.environ.get("AIRBALL_FLOOD_PIN", "1") == "1" and len(cpus) >= 2
    if run.pinned:
        os.sched_setaffinity(pid, {cpus[-1]})
    ports = [stack.ports.gcs_local, stack.ports.api_local]
    flooder = subprocess.Popen(
        [sys.executable, str(FLOODER), "--ports", ",".join(map(str, ports)),
         "--rate", str(rate), "--count", str(count_per_port), "--target", str(sysid)]
        + (["--cpu", str(cpus[0])] if run.pinned else []),
        stdout=subprocess.PIPE, text=True)
    try:
        assert json.loads(flooder.stdout.readline()).get("ready"), "flooder did not start"
        drops0 = sg.udp_sockets(ports)
        s2 = sched(pid)
        sim0 = v.sim_time_s()
        # The flood lasts until the flooder has sent its count, however long that takes here.
        run.flood_track, run.beats = track(v, truth, health, lambda: flooder.poll() is not None)
        run.sim_span_s = v.sim_time_s() - sim0
        s3 = sched(pid)
        out, _ = flooder.communicate(timeout=TRACK_GUARD_S)
    finally:
        if flooder.poll() is None:
            flooder.kill()
            flooder.wait(5)
    run.flood = json.loads(out.strip().splitlines()[-1])
    drops1 = sg.udp_sockets(ports)
    miss2 = dl_miss(health)
    run.poll_max_us = (ref_poll_max, health.maxima.get("POLL_MAX", 0))
    ghealth.pump(1.5)
    health.pump(0.1)
    run.sched = (s0, s1, s2, s3)
    run.miss = (miss0, miss1, miss2)
    run.drops = {p: sum(d for _, d in drops1[p]) - sum(d for _, d in drops0[p]) for p in drops1}
    run.ports = ports
    return run


def report(run) -> str:
    """The printed figures of a flood run (timing ones included; nothing judged here)."""
    f, (s0, s1, s2, s3) = run.flood, run.sched
    m0, m1, m2 = run.miss
    gport, aport = run.ports
    h, gh = run.health, run.ghealth
    misses, allowed, explained, extra_wait = run.deadline_bound()
    fmt = (lambda a, b: f"{b - a}" if a is not None and b is not None else "n/a")
    return "\n".join([
        f"flood: {f['sent']} datagrams in {f['elapsed_s']:.2f} s wall = "
        f"{[round(r) for r in f['rate_per_port']]}/s per port ({run.total_rate:.0f}/s total), "
        f"send errors {f['errors']}; {'pinned apart' if run.pinned else 'not pinned'}",
        f"deadline misses (DL_MISS): {fmt(m0, m1)} in {run.ref_sim_s:.1f} s undisturbed, "
        f"{fmt(m1, m2)} during {run.sim_span_s:.1f} s of flood (total since boot {m2}); "
        f"bound {allowed} = scaled undisturbed + {DEADLINE_SLACK} + {explained} explained by "
        f"{extra_wait:.2f} s of extra run-queue wait",
        f"longest link poll (POLL_MAX): {run.poll_max_us[0]} µs undisturbed, "
        f"{run.poll_max_us[1]} µs during the flood",
        f"autopilot loop thread: CPU {s1[0] - s0[0]:.2f} s undisturbed, {s3[0] - s2[0]:.2f} s "
        f"during the flood; CPU per 4 ms tick during the flood "
        f"{1000 * run.cpu_per_tick_s:.3f} ms; waited for a CPU {s1[1] - s0[1]:.2f} s "
        f"undisturbed, {s3[1] - s2[1]:.2f} s during the flood",
        f"GCS link: received {gh.get('RX_DGRAM')} datagrams, deferred polls "
        f"{gh.get('RX_DEFER')}, framing errors {gh.get('RX_BAD')}, shed {gh.get('RX_SHED')}; "
        f"kernel drops {run.drops[gport]}",
        f"API link: received {h.get('RX_DGRAM')} datagrams, deferred polls "
        f"{h.get('RX_DEFER')}, framing errors {h.get('RX_BAD')}, shed {h.get('RX_SHED')}; "
        f"kernel drops {run.drops[aport]}",
        f"flight: max deviation from the hover {1000 * run.ref_dev_m:.1f} mm undisturbed, "
        f"{1000 * run.flood_dev_m:.1f} mm during the flood; {len(run.beats)} HEARTBEATs in "
        f"{run.sim_span_s:.1f} s (vehicle time) of flood",
    ])
