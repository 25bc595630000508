"""Both processes of one test instance (`Stack`) and the instance lease they run on.

Used by `tests/conftest.py` (fixtures) and by measurement scripts outside pytest
(`scripts/flood_timing.py`). Every port comes from a lease (`harness/instances.py`): an
instance whose six ports no other test run holds and that are free to bind right before the
start; a binary that still finds a port taken (an outside process bound it after the check)
makes `Stack.start` start both again on another leased instance.
"""
import os

from harness import instances, processes

_BASE = os.environ.get("AIRBALL_INSTANCE_BASE")
POOL = list(range(int(_BASE), int(_BASE) + 9)) if _BASE else instances.POOL
_last_instance = [None]
# Starts of a stack that may each lose a port to an outside process before giving up.
_START_ATTEMPTS = 4


def lease_instance():
    """A lease on a free instance of POOL other than the one the previous test used (its
    datagrams may still be in flight)."""
    lease = instances.acquire(POOL, avoid={_last_instance[0]})
    _last_instance[0] = lease.ports.instance
    return lease


class Stack:
    """Both processes of one instance, restartable (for restart and fault tests)."""

    def __init__(self, ports, test_dir, speed_factor="max", sim_args=(), ap_args=(),
                 lease=None):
        self.ports = ports
        self.lease = lease
        self.dir = test_dir
        self.speed_factor = speed_factor
        self.sim_args = list(sim_args)
        self.ap_args = list(ap_args)
        self.params_file = test_dir / "params.toml"
        self.sim = None
        self.autopilot = None

    def start_sim(self):
        self.sim = processes.start(
            "airball-sitl",
            ["--instance", self.ports.instance, "--speed-factor", self.speed_factor,
             *self.sim_args],
            self.dir, ready_text="listening")
        return self.sim

    def start_autopilot(self):
        self.autopilot = processes.start(
            "airball-autopilot",
            ["--instance", self.ports.instance, "--params", self.params_file,
             "--gcs-remote", f"127.0.0.1:{self.ports.gcs_remote}", *self.ap_args],
            self.dir, ready_text="airball-autopilot: instance")
        return self.autopilot

    def start(self):
        """Start both processes; on a port taken between the lease's check and the binary's
        bind, stop them and start again on another leased instance."""
        for attempt in range(_START_ATTEMPTS):
            try:
                self.start_sim()
                self.start_autopilot()
                return self
            except (RuntimeError, TimeoutError) as e:
                self.stop()
                if (self.lease is None or attempt + 1 == _START_ATTEMPTS
                        or not instances.bind_failure(str(e))):
                    raise
                self.lease.move(POOL)

    def stop(self):
        for p in (self.autopilot, self.sim):
            if p is not None:
                p.stop()
