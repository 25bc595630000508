"""Start and stop the Air-Ball binaries for one test, on per-test instance ports.

Only processes started here are ever stopped, and only by their PID (Popen handle). Logs go to
files in the test's directory so a failed test keeps them.
"""
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def bin_dir() -> Path:
    d = os.environ.get("AIRBALL_BIN_DIR")
    if d:
        return Path(d)
    return REPO / "target" / "release"


@dataclass
class Ports:
    """The instance's ports (DESIGN §1): all on 127.0.0.1."""

    instance: int

    @property
    def sim_tcp(self) -> int:
        return 4560 + self.instance

    @property
    def truth_udp(self) -> int:
        return 19410 + self.instance

    @property
    def api_local(self) -> int:
        return 14580 + self.instance

    @property
    def api_remote(self) -> int:
        return 14540 + self.instance

    @property
    def gcs_local(self) -> int:
        return 18570 + self.instance

    @property
    def gcs_remote(self) -> int:
        # PX4 sends every instance's GCS link to 14550; tests give each instance its own port
        # so that a test's ground station never hears another instance.
        return 14450 + self.instance


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    log_path: Path
    _log: object = field(repr=False, default=None)

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, timeout: float = 5.0) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout)
        if self._log:
            self._log.close()
            self._log = None
        return self.popen.returncode

    def kill9(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait(5)

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""


#: Flags every simulator started by the tests gets: the fault cards inject failures on the
#: ground-truth socket (harness.faults), which airball-sitl obeys only when told so.
SITL_TEST_FLAGS = ["--allow-failure-injection"]


def start(name: str, args: list, log_dir: Path, ready_text: str | None = None,
          ready_timeout: float = 20.0, failure_injection: bool = True) -> Proc:
    """Start a binary from the build directory; wait for `ready_text` in its output.

    `airball-sitl` gets SITL_TEST_FLAGS unless `failure_injection` is False (a card that
    checks the simulator's default refuses injection).
    """
    if name == "airball-sitl" and failure_injection:
        args = [*SITL_TEST_FLAGS, *args]
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f"{name}.log"
    log = open(log_path, "wb")
    exe = bin_dir() / name
    if not exe.exists():
        raise FileNotFoundError(f"{exe} not built (cargo build --release)")
    popen = subprocess.Popen([str(exe), *map(str, args)], stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL)
    proc = Proc(name, popen, log_path, log)
    if ready_text:
        deadline = time.monotonic() + ready_timeout
        while time.monotonic() < deadline:
            if ready_text in proc.log_text():
                return proc
            if not proc.alive():
                raise RuntimeError(f"{name} exited early:\n{proc.log_text()}")
            time.sleep(0.02)
        proc.stop()
        raise TimeoutError(f"{name} not ready after {ready_timeout}s:\n{proc.log_text()}")
    return proc
