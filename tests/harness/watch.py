"""Watch a vehicle while something is done to it: what the autopilot said (HEARTBEATs with arm
state and mode, STATUSTEXTs) and what the vehicle really did (the simulator's ground truth),
both on the vehicle's clock.

Waits are in vehicle (sim) time with a wall-clock guard, so a stalled process fails the test
instead of hanging it, and the same test holds at any speed factor.
"""
import math
import time

from . import gcs
from .vehicle import PX4_MODES

INF = float("inf")


def custom_mode(name: str) -> int:
    """PX4 HEARTBEAT custom_mode of a mode name (main << 16 | sub << 24)."""
    main, sub = PX4_MODES[name]
    return (main << 16) | (sub << 24)


def mode_name(cm: int) -> str:
    """The PX4_MODES name of a custom_mode (LOITER and HOLD are one mode: HOLD)."""
    for name in ("HOLD", "TAKEOFF", "LAND", "RTL", "MISSION", "OFFBOARD", "POSCTL"):
        if custom_mode(name) == cm:
            return name
    return f"0x{cm:08x}"


class Watch:
    """Heartbeats, texts and the ground-truth track while a disturbance runs."""

    def __init__(self, v, truth, keep=()):
        self.v, self.truth = v, truth
        self.keep = set(keep)     # other message types to keep, in `kept`
        self.kept = []            # (vehicle time [s], message)
        self.heartbeats = []      # (vehicle time [s], armed, custom_mode)
        self.texts = []           # (vehicle time [s], text)
        self.track = []           # (truth time [s], north, east, down) [m]
        self.alt_min, self.alt_max = INF, -INF
        self._chunks = {}         # STATUSTEXT id → chunks so far (MAVLink 2 long texts)
        # Loop-health counters of this link (NAMED_VALUE_INT, autopilot/src/link/egress.rs):
        # name → (vehicle time of the report, value).
        self.health = {}

    def reset_band(self):
        """Forget the altitude band and the track (start a new measurement)."""
        self.alt_min, self.alt_max = INF, -INF
        self.track = []

    def _note(self, m):
        t = m.get_type()
        if t == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.heartbeats.append((self.v.sim_time_s(), gcs.armed_flag(m), m.custom_mode))
        elif t == "STATUSTEXT":
            self._statustext(m)
        elif t == "NAMED_VALUE_INT" and m.get_srcComponent() == 1:
            name = m.name if isinstance(m.name, str) else m.name.decode("ascii", "replace")
            self.health[name.rstrip("\x00")] = (self.v.sim_time_s(), m.value)
        if t in self.keep:
            self.kept.append((self.v.sim_time_s(), m))

    def _statustext(self, m):
        """Texts longer than 50 bytes come in chunks sharing an `id`; the last chunk is the one
        shorter than 50 (MAVLink STATUSTEXT spec). Record whole texts."""
        text = m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace")
        text = text.rstrip("\x00")
        sid = getattr(m, "id", 0)
        if not sid:
            self.texts.append((self.v.sim_time_s(), text))
            return
        parts = self._chunks.setdefault(sid, [])
        parts.append(text)
        if len(text) < 50:
            self.texts.append((self.v.sim_time_s(), "".join(self._chunks.pop(sid))))

    def drain(self):
        """Record everything the autopilot has sent so far (no waiting)."""
        while True:
            m = self.v.conn.recv_match(blocking=False)
            if m is None:
                return
            self.v._note(m)
            self._note(m)

    def step(self, wall_s=0.02):
        """Read the autopilot for up to `wall_s`, then one fresh truth sample."""
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            m = self.v.recv(timeout=max(0.001, end - time.monotonic()))
            if m is None:
                break
            self._note(m)
        o = gcs.fresh_truth(self.truth)
        if o is not None:
            self.track.append((o.time_usec * 1e-6, o.x, o.y, o.z))
            self.alt_min, self.alt_max = min(self.alt_min, -o.z), max(self.alt_max, -o.z)

    def run_for(self, sim_s, each=None, every_sim_s=0.05):
        """Watch for `sim_s` of vehicle time, calling `each()` every `every_sim_s`; returns the
        (start, end) vehicle times."""
        return self.run_until(lambda: False, sim_s, each, every_sim_s, must=False)

    def run_until(self, pred, sim_timeout_s, each=None, every_sim_s=0.05, must=True):
        """Watch until `pred()` holds (True) or `sim_timeout_s` of vehicle time passed; with
        `must`, a timeout fails the test. Returns (start, end) vehicle times."""
        self.drain()
        t0 = self.v.sim_time_s()
        next_t = t0
        deadline = time.monotonic() + sim_timeout_s * 5 + 60
        while self.v.sim_time_s() - t0 < sim_timeout_s:
            assert time.monotonic() < deadline, "vehicle clock stalled"
            if each is not None and self.v.sim_time_s() >= next_t:
                each()
                next_t += every_sim_s
            self.step()
            if pred():
                return t0, self.v.sim_time_s()
        assert not must, f"condition not met within {sim_timeout_s} s of vehicle time"
        return t0, self.v.sim_time_s()

    def exchange(self, send, pred, sim_timeout_s=2.0):
        """`send()` once, then watch until `pred(message)` holds for a kept message that
        arrived after the send; returns it (None on timeout)."""
        n = len(self.kept)
        send()
        found = []

        def got():
            for _t, m in self.kept[n:]:
                if pred(m):
                    found.append(m)
                    return True
            return False
        self.run_until(got, sim_timeout_s, must=False)
        return found[0] if found else None

    def health_report(self, sim_timeout_s=3.0):
        """The loop-health counters of a report that arrives from now on: {name: value}."""
        self.drain()
        since = self.v.sim_time_s()

        def fresh():
            return "RX_BAD" in self.health and self.health["RX_BAD"][0] > since
        self.run_until(fresh, sim_timeout_s)
        # The report's messages arrive together: take the rest of them too.
        self.step()
        return {k: v for k, (_t, v) in self.health.items()}

    # -- what happened -------------------------------------------------------------------------
    def last_heartbeat(self):
        return self.heartbeats[-1] if self.heartbeats else None

    def mode_is(self, name) -> bool:
        hb = self.last_heartbeat()
        return hb is not None and hb[2] == custom_mode(name)

    def first_change(self, since_s, away_from=None, to=None):
        """Vehicle time of the first heartbeat after `since_s` whose mode is not `away_from`
        (or is `to`); None if there is none."""
        for t, _armed, cm in self.heartbeats:
            if t < since_s:
                continue
            if away_from is not None and cm != custom_mode(away_from):
                return t
            if to is not None and cm == custom_mode(to):
                return t
        return None

    def disarmed_at(self, since_s=0.0):
        """Vehicle time of the first disarmed heartbeat after `since_s` (None if none)."""
        return next((t for t, armed, _ in self.heartbeats if t >= since_s and not armed), None)

    def text_seen(self, fragment, since_s=0.0) -> bool:
        return any(fragment in text for t, text in self.texts if t >= since_s)

    def horizontal_spread(self, since_s=0.0, about=None):
        """Largest horizontal distance of the truth track after `since_s` from `about` (north,
        east), or from its first sample [m]."""
        pts = [(n, e) for t, n, e, _d in self.track if t >= since_s]
        if not pts:
            return 0.0
        ref = about if about is not None else pts[0]
        return max(math.hypot(n - ref[0], e - ref[1]) for n, e in pts)
