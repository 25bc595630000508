"""pytest fixtures: start `airball-sitl` and `airball-autopilot` on per-test instance ports.

Each test leases its own instance number (`harness/instances.py`): one whose six ports are
unlocked by any other test run on the machine and free to bind right before the test starts,
locked until it ends, and never the previous test's. The pool is instances 1-39 (without 10),
or AIRBALL_INSTANCE_BASE..+8 when that is set. A stack whose binary finds a port taken anyway
(an outside process bound it after the check) is started again on another instance. Each test
also gets its own parameter file and log directory. Only the processes a fixture started are
stopped, by PID. A failed test keeps its logs under `tests/logs/<test name>/`.
"""
import os
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from harness.stack import Stack, lease_instance  # noqa: E402
from harness.vehicle import Truth, Vehicle  # noqa: E402

LOG_ROOT = Path(__file__).resolve().parent / "logs"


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
def port_lease():
    lease = lease_instance()
    yield lease
    lease.release()


@pytest.fixture
def ports(port_lease):
    return port_lease.ports


@pytest.fixture
def stack_factory(port_lease, test_dir):
    stacks = []

    def make(**kw):
        s = Stack(port_lease.ports, test_dir, lease=port_lease, **kw)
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
