"""pytest fixtures: start `airball-sitl` and `airball-autopilot` on per-test instance ports.

Each test gets its own instance number (1-9 cycling, or from AIRBALL_INSTANCE_BASE on so that
two suites can run side by side on one machine; tests run one at a time), its own
parameter file and log directory. Only the processes a fixture started are stopped, by PID.
A failed test keeps its logs under `tests/logs/<test name>/`.
"""
import itertools
import os
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness import processes  # noqa: E402
from harness.vehicle import Truth, Vehicle  # noqa: E402

LOG_ROOT = Path(__file__).resolve().parent / "logs"
_INSTANCE_BASE = int(os.environ.get("AIRBALL_INSTANCE_BASE", "1"))
_instances = itertools.cycle(range(_INSTANCE_BASE, _INSTANCE_BASE + 9))


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


@pytest.fixture
def test_dir(request):
    d = LOG_ROOT / request.node.name.replace("/", "_")
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    yield d
    failed = any(getattr(request.node, f"rep_{w}", None) and getattr(request.node, f"rep_{w}").failed
                 for w in ("setup", "call"))
    if not failed and not os.environ.get("AIRBALL_KEEP_LOGS"):
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def ports():
    return processes.Ports(next(_instances))


class Stack:
    """Both processes of one instance, restartable (for restart and fault tests)."""

    def __init__(self, ports, test_dir, speed_factor="max", sim_args=(), ap_args=()):
        self.ports = ports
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
            self.dir, ready_text="airball-autopilot")
        return self.autopilot

    def start(self):
        self.start_sim()
        self.start_autopilot()
        return self

    def stop(self):
        for p in (self.autopilot, self.sim):
            if p is not None:
                p.stop()


@pytest.fixture
def stack_factory(ports, test_dir):
    stacks = []

    def make(**kw):
        s = Stack(ports, test_dir, **kw)
        stacks.append(s)
        return s

    yield make
    for s in stacks:
        s.stop()


@pytest.fixture
def stack(stack_factory):
    """Both processes at a modest speed-up, so a Python ground station keeps pace."""
    return stack_factory(speed_factor="5").start()


@pytest.fixture
def vehicle(stack):
    v = Vehicle(stack.ports.api_remote)
    v.wait_heartbeat(timeout=30)
    yield v
    v.close()


@pytest.fixture
def truth(stack):
    t = Truth(stack.ports.truth_udp)
    yield t
    t.close()
