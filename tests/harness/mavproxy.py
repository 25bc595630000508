"""Run MAVProxy headless for a test, with the `mp_flightcard` module, and read its events.

MAVProxy is started from the test's Python environment (`mavproxy.py` next to the
interpreter), with `--daemon` (no prompt), its state and logs in the test's directory, and only
the loopback master URL it is given. Only this process is stopped, by its PID.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

from .processes import Proc

HARNESS = Path(__file__).resolve().parent


def script() -> Path | None:
    exe = Path(sys.executable).parent / "mavproxy.py"
    return exe if exe.exists() else None


def start(master: str, test_dir: Path, card: dict) -> tuple[Proc, Path]:
    """Start MAVProxy on `master` (e.g. `udpin:127.0.0.1:14451`); returns (process, events)."""
    state = test_dir / "mavproxy"
    state.mkdir(parents=True, exist_ok=True)
    events = test_dir / "mavproxy-events.jsonl"
    events.write_text("")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(HARNESS), env.get("PYTHONPATH")) if p)
    env["AIRBALL_MP_CARD"] = json.dumps(card)
    env["AIRBALL_MP_EVENTS"] = str(events)
    env["MAVLINK20"] = "1"
    log_path = test_dir / "mavproxy.log"
    log = open(log_path, "wb")
    popen = subprocess.Popen(
        [sys.executable, "-u", str(script()), f"--master={master}", "--daemon",
         f"--state-basedir={state}", "--load-module=mp_flightcard"],
        stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, cwd=state)
    return Proc("mavproxy", popen, log_path, log), events


def read_events(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        if line.strip():
            out.append(json.loads(line))
    return out
