"""Instance numbers whose ports nothing else holds, leased for the length of one test.

The binaries derive every port from `--instance i` (DESIGN §1, `processes.Ports`): simulator
TCP 4560+i, ground truth UDP 19410+i, API link 14580+i → 14540+i, GCS link 18570+i → the
test's 14450+i. A fixed instance collides with whatever else runs on the machine: a vehicle
someone started by hand, another engineer's test suite, `airball sim`. So a lease

1. takes a lock per *port* (not per instance: 14540+i of one instance is 14580+(i−40) of
   another) by binding the Linux abstract-namespace Unix socket `airball-port-<port>`, which
   one socket at a time can hold and the kernel frees when its holder exits, however it exits;
   the Rust tests lease through the same names (`missions::runner::ports::PortLease`), so two
   test runs on one machine, or two fixtures in one run, never share a port;
2. checks that each port can be bound on 127.0.0.1 right now (TCP with SO_REUSEADDR, as Rust's
   `TcpListener` binds; UDP without), which finds the processes that do not take our locks;
3. holds the locks until released (end of the test), so nobody using this module takes them
   while the test's processes restart.

Between the check and the binaries' own bind a process that does not use these locks may still
take a port; `conftest.Stack.start` therefore retries on another lease when a binary reports
"Address already in use". A killed test run leaves nothing held.
"""
import errno
import random
import socket

from harness.processes import Ports

# Instances 1-39 without 10: below 40 the six port ranges do not overlap each other
# (14541-14579 API remotes, 14581-14619 API links), and instance 10's API remote would be
# 14550, where QGroundControl listens. Instance 0 is left to a vehicle started by hand.
POOL = [i for i in range(1, 40) if i != 10]



def instance_ports(p: Ports):
    """(port, socket type) of every port instance `p.instance` uses on 127.0.0.1."""
    return [(p.sim_tcp, socket.SOCK_STREAM), (p.truth_udp, socket.SOCK_DGRAM),
            (p.api_local, socket.SOCK_DGRAM), (p.api_remote, socket.SOCK_DGRAM),
            (p.gcs_local, socket.SOCK_DGRAM), (p.gcs_remote, socket.SOCK_DGRAM)]


def port_free(port: int, kind: int) -> bool:
    """Whether `port` can be bound on 127.0.0.1 now (the probe socket is closed again)."""
    s = socket.socket(socket.AF_INET, kind)
    try:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        return True
    except OSError as e:
        if e.errno in (errno.EADDRINUSE, errno.EACCES):
            return False
        raise
    finally:
        s.close()


class Lease:
    """Locks on the ports of one instance; `ports` is the instance's `Ports`."""

    def __init__(self, ports: Ports, locks: list):
        self.ports = ports
        self._locks = locks

    def move(self, pool=None) -> None:
        """Re-lease on another instance (the current one lost a port to an outsider) and change
        `self.ports.instance` in place, so every holder of `ports` sees the new numbers."""
        new = acquire(pool, avoid={self.ports.instance})
        self.release()
        self.ports.instance = new.ports.instance
        self._locks, new._locks = new._locks, []

    def release(self) -> None:
        for s in self._locks:
            s.close()   # frees the abstract name
        self._locks = []


def lock_port(port: int):
    """The lock of `port` (a bound abstract Unix socket), or None when someone holds it."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        s.bind(f"\0airball-port-{port}".encode())
        return s
    except OSError:
        s.close()
        return None


def try_lease(instance: int):
    """A lease on `instance` if all its ports are unlocked and free, else None."""
    p = Ports(instance)
    locks = []
    for port, kind in instance_ports(p):
        lock = lock_port(port)
        if lock is not None:
            locks.append(lock)
        if lock is None or not port_free(port, kind):
            for s in locks:
                s.close()
            return None
    return Lease(p, locks)


def acquire(pool=None, prefer=None, avoid=()) -> Lease:
    """Lease the first free instance of `pool` (default POOL), trying `prefer` first and then
    the rest from a random start (two runs started together rarely probe the same one first).
    Instances in `avoid` (one that just failed to bind) are tried last."""
    pool = list(POOL if pool is None else pool)
    start = random.randrange(len(pool))
    order = pool[start:] + pool[:start]
    if prefer is not None and prefer in order:
        order.remove(prefer)
        order.insert(0, prefer)
    order = [i for i in order if i not in avoid] + [i for i in order if i in avoid]
    for i in order:
        lease = try_lease(i)
        if lease is not None:
            return lease
    raise RuntimeError(f"no instance of {pool} has all its ports free")


def bind_failure(text: str) -> bool:
    """Whether a binary's output says one of its ports was taken (EADDRINUSE)."""
    return "Address already in use" in text or "os error 98" in text
