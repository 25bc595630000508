"""A MAVProxy module that flies one flight card through MAVProxy's own commands and link.

Loaded by `tests/test_mavproxy.py` as `mavproxy.py ... --load-module=mp_flightcard` with this
directory on PYTHONPATH. It drives MAVProxy the way an operator at its prompt would
(`param set`, `arm throttle`, `takeoff`, `long DO_SET_MODE`, `long NAV_LAND`), checks each step against
MAVProxy's own state (its parameter cache, `motors_armed()`, the decoded PX4 flight mode,
LOCAL_POSITION_NED), and writes one JSON line per event to the file named by
`AIRBALL_MP_EVENTS`; the test reads that file and checks ground truth independently.

MAVProxy has no command for a *streamed* local-NED position setpoint (its `position` command is
one BODY_NED message, which PX4 refuses), so the offboard phase streams
SET_POSITION_TARGET_LOCAL_NED at 25 Hz (wall) over MAVProxy's master link, as a MAVProxy module
or a companion script would.

Card parameters come from `AIRBALL_MP_CARD` (JSON): height_m, offboard_delta_ned [x, y, z]
(from the hover point), param_name, param_value, step_timeout_s (wall). Holds are timed in
vehicle time (`time_boot_ms` of the telemetry MAVProxy receives).
"""
import json
import math
import os
import time
import traceback

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil


class FlightCard(mp_module.MPModule):
    def __init__(self, mpstate):
        super().__init__(mpstate, "mp_flightcard", "Air-Ball flight card")
        self.sim_s = 0.0
        self.card = json.loads(os.environ.get("AIRBALL_MP_CARD", "{}"))
        self.events = open(os.environ["AIRBALL_MP_EVENTS"], "a", buffering=1)
        self.step_timeout = float(self.card.get("step_timeout_s", 60.0))
        self.param_count = None
        self.home_amsl = None
        self.local = None
        self.ground_z = None
        self.home_after_arm = False
        self.sim_s = 0.0
        self.hb_mode = None
        self.acks = []
        self.texts = []
        self.stage = "wait_params"
        self.stage_t0 = time.monotonic()
        self.last_sp = 0.0
        self.hold_since = None
        self.offboard_t0 = None
        self.done = False
        self.event("loaded")

    # -- bookkeeping ---------------------------------------------------------------------------
    def event(self, kind, **kw):
        kw.update(event=kind, wall=time.monotonic(), sim=self.sim_s)
        self.events.write(json.dumps(kw) + "\n")

    def goto(self, stage):
        self.event("stage", stage=stage)
        self.stage = stage
        self.stage_t0 = time.monotonic()
        self.hold_since = None

    def finish(self, ok, why=""):
        if not self.done:
            self.done = True
            self.event("finished", ok=ok, why=why, stage=self.stage)
            self.mpstate.status.stop_event.set()

    def mavlink_packet(self, m):
        t = m.get_type()
        tb = getattr(m, "time_boot_ms", None)
        if tb is not None:
            self.sim_s = max(self.sim_s, tb / 1000.0)
        if t == "PARAM_VALUE":
            self.param_count = m.param_count
        elif t == "HOME_POSITION":
            self.home_amsl = m.altitude / 1000.0
            if self.stage == "wait_armed" and self.master.motors_armed():
                self.home_after_arm = True
        elif t == "LOCAL_POSITION_NED":
            self.local = (m.x, m.y, m.z)
        elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.hb_mode = mavutil.interpret_px4_mode(m.base_mode, m.custom_mode)
        elif t == "COMMAND_ACK":
            self.acks.append((m.command, m.result))
            self.event("ack", command=m.command, result=m.result)
        elif t == "STATUSTEXT":
            self.texts.append(m.text)
            self.event("statustext", text=m.text)

    def cmd(self, line):
        self.event("command", line=line)
        self.mpstate.functions.process_stdin(line)

    def held(self, cond, seconds):
        """True once `cond` has been true continuously for `seconds` of vehicle time."""
        now = self.sim_s
        if not cond:
            self.hold_since = None
            return False
        if self.hold_since is None:
            self.hold_since = now
        return now - self.hold_since >= seconds

    def stream_setpoint(self, ned):
        now = time.monotonic()
        if now - self.last_sp < 0.04:
            return
        self.last_sp = now
        # LOCAL_NED position only: ignore velocity, acceleration, yaw and yaw rate (3576).
        self.master.mav.set_position_target_local_ned_send(
            0, self.target_system, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 3576,
            ned[0], ned[1], ned[2], 0, 0, 0, 0, 0, 0, 0, 0)

    # -- the card ------------------------------------------------------------------------------
    def idle_task(self):
        if self.done:
            return
        try:
            self.step()
        except Exception:
            # MAVProxy swallows exceptions from idle tasks; a broken card must fail the test.
            self.finish(False, traceback.format_exc())

    def step(self):
        if time.monotonic() - self.stage_t0 > self.step_timeout:
            self.finish(False, f"timeout in {self.stage}")
            return
        height = float(self.card.get("height_m", 2.5))
        delta = self.card.get("offboard_delta_ned", [1.0, 0.5, 0.0])
        s = self.stage
        if s == "wait_params":
            n = len(self.mav_param) if self.mav_param is not None else 0
            if self.param_count and n >= self.param_count:
                sysauto = self.mav_param.get("SYS_AUTOSTART")
                self.event("params", count=n, param_count=self.param_count,
                           SYS_AUTOSTART=sysauto,
                           MIS_TAKEOFF_ALT=self.mav_param.get("MIS_TAKEOFF_ALT"))
                self.cmd(f"param set {self.card['param_name']} {self.card['param_value']}")
                self.goto("wait_param_set")
        elif s == "wait_param_set":
            v = self.mav_param.get(self.card["param_name"])
            if v is not None and abs(v - float(self.card["param_value"])) < 1e-6:
                self.event("param_set", name=self.card["param_name"], value=v)
                self.cmd("arm throttle")
                self.goto("wait_armed")
        elif s == "wait_armed":
            if self.master.motors_armed() and self.local is not None:
                if self.ground_z is None:
                    self.ground_z = self.local[2]
                    self.event("armed", local=self.local)
                # PX4 sets home at arming; wait for the HOME_POSITION sent after it.
                if not self.home_after_arm:
                    return
                # PX4 persona: NAV_TAKEOFF p7 is AMSL, so a PX4 user types home + height.
                self.cmd(f"takeoff {self.home_amsl + height:.3f}")
                self.goto("wait_takeoff")
        elif s == "wait_takeoff":
            up = self.ground_z - self.local[2]
            if self.held(abs(up - height) < 0.10 and self.hb_mode == "LOITER", 1.0):
                self.event("hover", local=self.local, mode=self.hb_mode, home_amsl=self.home_amsl)
                self.hover = self.local
                self.target = [h + d for h, d in zip(self.hover, delta)]
                self.goto("offboard_prime")
        elif s == "offboard_prime":
            # PX4 needs the stream before the switch (COM_OF_LOSS_T): prime with the hover point.
            self.stream_setpoint(self.hover)
            if self.held(True, 0.5):
                # `mode OFFBOARD` is broken in MAVProxy 1.8.75 for any PX4 autopilot (it hands
                # pymavlink's px4_map tuple to set_mode: "required argument is not a float"),
                # so send what it would have sent: DO_SET_MODE(CUSTOM, main 6 = OFFBOARD).
                self.cmd("long DO_SET_MODE 1 6 0")
                self.goto("offboard_wait_mode")
        elif s == "offboard_wait_mode":
            self.stream_setpoint(self.hover)
            if self.hb_mode == "OFFBOARD":
                self.event("offboard", local=self.local)
                self.goto("offboard_fly")
        elif s == "offboard_fly":
            target = self.target
            self.stream_setpoint(target)
            err = math.dist(self.local, target)
            if self.held(err < 0.10 and self.hb_mode == "OFFBOARD", 1.0):
                self.event("offboard_reached", local=self.local, err=err)
                self.cmd("long NAV_LAND")
                self.goto("wait_land_mode")
        elif s == "wait_land_mode":
            if self.hb_mode == "LAND":
                self.event("landing", local=self.local)
                self.goto("wait_disarmed")
            else:
                # Until the switch shows, keep the offboard stream alive (no loss failsafe).
                self.stream_setpoint(self.target)
        elif s == "wait_disarmed":
            if not self.master.motors_armed():
                self.event("disarmed", local=self.local)
                self.finish(True)


def init(mpstate):
    return FlightCard(mpstate)
