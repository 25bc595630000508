"""A fast MAVLink flooder, run as its own process by tests/test_flood.py:

    python tests/harness/flood.py --ports 18571,14581 --rate 50000 --count 500000 --target 2

Every frame is encoded before the clock starts (pymavlink, MAVLink 2) and the loop is a raw
`sendto` per datagram, paced to `--rate` datagrams per second *per port*, round-robin over the
ports. The mix is what a broken or hostile neighbour on the link sends:

- valid GCS HEARTBEATs from a foreign system (they reach the failsafe timer),
- valid messages the vehicle ignores (SYSTEM_TIME, ATTITUDE from another system),
- valid COMMAND_LONGs with an unknown command id addressed to the vehicle (each one costs the
  vehicle a COMMAND_ACK UNSUPPORTED: ingress and egress work),
- frames with a bad CRC, truncated frames and random bytes.

With `--count N` it stops once every port was sent N datagrams, however long that takes (the
rate is then a ceiling the machine may not reach: the flood's size is fixed, its length is
not); with `--seconds S` only, after S seconds of wall time. Prints one JSON line: datagrams
sent per port, elapsed wall time [s], achieved rate per port [datagrams/s], send errors.
"""
import argparse
import json
import os
import random
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402


def frames(target_system: int, n: int = 2000, seed: int = 1):
    rng = random.Random(seed)
    mav = mavlink.MAVLink(None, srcSystem=200, srcComponent=190)
    out = []
    for i in range(n):
        mav.seq = i & 0xFF
        r = rng.random()
        if r < 0.30:
            m = mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4)
        elif r < 0.45:
            m = mav.system_time_encode(1_700_000_000_000_000 + i, i)
        elif r < 0.55:
            m = mav.attitude_encode(i, 0.1, 0.2, 0.3, 0, 0, 0)
        elif r < 0.65:
            m = mav.command_long_encode(target_system, 1, 31337, 0, i, 0, 0, 0, 0, 0, 0)
        else:
            m = None
        if m is not None:
            out.append(bytes(m.pack(mav)))
            continue
        good = bytes(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav))
        if r < 0.78:
            bad = bytearray(good)
            bad[rng.randrange(10, len(bad))] ^= 0x40
            out.append(bytes(bad))
        elif r < 0.88:
            out.append(good[: rng.randrange(1, len(good) - 1)])
        else:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(8, 80))))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ports", required=True)
    ap.add_argument("--rate", type=float, default=50_000.0, help="datagrams/s per port")
    ap.add_argument("--seconds", type=float, default=None,
                    help="stop after this wall time (default: 10 s without --count)")
    ap.add_argument("--count", type=int, default=None, help="stop after N datagrams per port")
    ap.add_argument("--target", type=int, default=1, help="vehicle system id")
    ap.add_argument("--cpu", type=int, default=None, help="pin the flooder to this CPU")
    a = ap.parse_args()
    # A real attacker's CPU is not the vehicle's: either on a CPU of its own (the kernel's
    # loopback delivery, done in the sender's context, lands there too), or at the lowest
    # priority when it has to share.
    if a.cpu is not None:
        os.sched_setaffinity(0, {a.cpu})
    else:
        os.nice(19)
    ports = [int(p) for p in a.ports.split(",")]
    dests = [("127.0.0.1", p) for p in ports]
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in ports]
    for s in socks:
        s.setblocking(False)
    pool = frames(a.target)
    sent = [0] * len(ports)
    errors = 0
    batch = 200
    per_batch_s = batch / a.rate
    print(json.dumps({"ready": True}), flush=True)
    t0 = time.perf_counter()
    seconds = a.seconds if a.seconds is not None else (None if a.count else 10.0)
    end = t0 + seconds if seconds is not None else float("inf")
    k = 0
    n = len(pool)
    next_t = t0
    while True:
        now = time.perf_counter()
        if now >= end or (a.count is not None and min(sent) >= a.count):
            break
        if now < next_t:
            time.sleep(min(next_t - now, 0.002))
            continue
        chunk = pool[k:k + batch]
        k = k + batch if k + 2 * batch <= n else 0
        for j, s in enumerate(socks):
            st, d = s.sendto, dests[j]
            part = chunk if a.count is None else chunk[:max(0, a.count - sent[j])]
            done = 0
            try:
                for f in part:
                    st(f, d)
                    done += 1
            except OSError:
                # A full buffer or an ICMP error surfacing: the batch is cut short (with
                # --count the rest goes out in later batches).
                errors += 1
            sent[j] += done
        next_t += per_batch_s
        # Never bank more than 50 ms of credit after a stall: the rate stays a rate.
        next_t = max(next_t, time.perf_counter() - 0.05)
    elapsed = time.perf_counter() - t0
    print(json.dumps({
        "sent": sent,
        "elapsed_s": elapsed,
        "rate_per_port": [c / elapsed for c in sent],
        "errors": errors,
    }), flush=True)


if __name__ == "__main__":
    sys.exit(main())
