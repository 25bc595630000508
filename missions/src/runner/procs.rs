//! Child processes (`airball-sitl`, `airball-autopilot`): found next to the running executable
//! or in `AIRBALL_BIN_DIR`, started with their output in a log file, and stopped by PID on every
//! path — normal end, error, Ctrl-C and panic (the guard's `Drop`): SIGINT first, so they shut
//! down cleanly, SIGKILL after a grace period.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// Environment variable naming the directory of the binaries.
pub const BIN_DIR_ENV: &str = "AIRBALL_BIN_DIR";
/// Simulator binary.
pub const SITL_BIN: &str = "airball-sitl";
/// Autopilot binary.
pub const AUTOPILOT_BIN: &str = "airball-autopilot";
/// Grace period between SIGINT and SIGKILL.
pub const STOP_GRACE: Duration = Duration::from_secs(3);

/// Where the binaries are: `$AIRBALL_BIN_DIR`, else the directory of this executable
/// (`target/<profile>/`, where cargo puts every binary of the workspace).
pub fn bin_dir() -> io::Result<PathBuf> {
    if let Some(dir) = std::env::var_os(BIN_DIR_ENV) {
        return Ok(PathBuf::from(dir));
    }
    let exe = std::env::current_exe()?;
    exe.parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| io::Error::other("the executable has no parent directory"))
}

/// Path of binary `name` in [`bin_dir`], or an error saying how to build it.
pub fn locate_binary(name: &str) -> Result<PathBuf, String> {
    let dir = bin_dir().map_err(|e| format!("cannot find the binary directory: {e}"))?;
    let path = dir.join(name);
    if path.is_file() {
        Ok(path)
    } else {
        Err(format!(
            "{} not found (build it with `cargo build -p sitl -p autopilot` in the same \
             profile, or set {BIN_DIR_ENV})",
            path.display()
        ))
    }
}

/// A running child whose output goes to a log file; stopped when dropped.
pub struct ChildProcess {
    name: String,
    child: Child,
    log_path: PathBuf,
    status: Option<ExitStatus>,
}

impl ChildProcess {
    /// Start `exe args…` with stdout and stderr in `log_path` and stdin closed.
    pub fn spawn(name: &str, exe: &Path, args: &[String], log_path: &Path) -> io::Result<Self> {
        let log = File::create(log_path)?;
        let child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::from(log.try_clone()?))
            .stderr(Stdio::from(log))
            .spawn()?;
        Ok(Self {
            name: name.to_string(),
            child,
            log_path: log_path.to_path_buf(),
            status: None,
        })
    }

    /// Process name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Its log file.
    pub fn log_path(&self) -> &Path {
        &self.log_path
    }

    /// The log so far (lossy UTF-8).
    pub fn log_text(&self) -> String {
        std::fs::read(&self.log_path)
            .map(|b| String::from_utf8_lossy(&b).into_owned())
            .unwrap_or_default()
    }

    /// The last `lines` lines of the log, indented, for error messages.
    pub fn log_tail(&self, lines: usize) -> String {
        let text = self.log_text();
        let all: Vec<&str> = text.lines().collect();
        let start = all.len().saturating_sub(lines);
        all[start..]
            .iter()
            .map(|l| format!("    {l}"))
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Exit status if it has exited (never blocks).
    pub fn exited(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    /// Wait until `text` appears in the output; fails if the process exits, `timeout` passes or
    /// `interrupted` says so.
    pub fn wait_ready(
        &mut self,
        text: &str,
        timeout: Duration,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<(), String> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.log_text().contains(text) {
                return Ok(());
            }
            if let Some(status) = self.exited() {
                return Err(format!(
                    "{} exited ({status}) before it was ready:\n{}",
                    self.name,
                    self.log_tail(20)
                ));
            }
            if interrupted() {
                return Err("interrupted".to_string());
            }
            if Instant::now() > deadline {
                return Err(format!(
                    "{} printed no `{text}` within {:.0} s:\n{}",
                    self.name,
                    timeout.as_secs_f64(),
                    self.log_tail(20)
                ));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stop it: SIGINT, then SIGKILL if it is still running after `grace`. Returns the exit
    /// status (None if it could not be reaped).
    pub fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        if let Some(status) = self.exited() {
            return Some(status);
        }
        if let Ok(pid) = i32::try_from(self.child.id()) {
            // ESRCH (already gone) is fine: the wait below reaps it.
            let _ = kill(Pid::from_raw(pid), Signal::SIGINT);
        }
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if let Some(status) = self.exited() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        self.status = self.child.wait().ok();
        self.status
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        self.stop(STOP_GRACE);
    }
}

/// Children stopped in reverse start order (the autopilot before the simulator it talks to).
#[derive(Default)]
pub struct ProcessGroup {
    procs: Vec<ChildProcess>,
}

impl ProcessGroup {
    /// Empty group.
    pub fn new() -> Self {
        Self::default()
    }

    /// Take ownership of a started child.
    pub fn push(&mut self, p: ChildProcess) -> &mut ChildProcess {
        self.procs.push(p);
        let last = self.procs.len() - 1;
        &mut self.procs[last]
    }

    /// The first child that has exited, with its status.
    pub fn first_exited(&mut self) -> Option<(&ChildProcess, ExitStatus)> {
        let i = self.procs.iter_mut().position(|p| p.exited().is_some())?;
        let p = &self.procs[i];
        p.status.map(|s| (p, s))
    }

    /// Stop all, last started first; returns (name, status) of each.
    pub fn stop_all(&mut self) -> Vec<(String, Option<ExitStatus>)> {
        let mut out = Vec::new();
        while let Some(mut p) = self.procs.pop() {
            let status = p.stop(STOP_GRACE);
            out.push((p.name.clone(), status));
        }
        out
    }
}

impl Drop for ProcessGroup {
    fn drop(&mut self) {
        self.stop_all();
    }
}
