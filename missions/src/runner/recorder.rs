//! The run log: ground truth, reference, tracked setpoint and rotor state combined into
//! [`LogRow`]s, streamed to CSV and kept in memory for the report.
//!
//! A killed run's CSV reads up to shortly before the kill: [`RunLog`] flushes itself at the
//! first row [`FLUSH_INTERVAL`] (200 ms wall, the tlog's bound) or more after its last flush,
//! whatever its caller does, so at most that interval (plus the gap to the next row, 20 ms of
//! sim time at the 50 Hz log rate) of rows sits in memory. The file may end in a partial row
//! (the CSV writer also writes its 8 KiB buffer out when it fills, mid-row): a reader of a
//! killed run's log takes the rows up to the last newline.

use std::fs::File;
use std::path::Path;
use std::time::{Duration, Instant};

use mavlink_ext::airball::{MavMessage, ODOMETRY_DATA};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::tlog::FLUSH_INTERVAL;
use super::vehicle::Actuators;
use crate::Reference;
use crate::report::{LogRow, LogSample, LogWriter, ROTORS, ReportError};

/// One ground-truth sample from the simulator (its NED frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Sim time [µs].
    pub time_us: u64,
    /// Position [m], NED.
    pub p_ned: Vector3<f64>,
    /// Velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// Attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// Body rate [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
}

impl TruthSample {
    /// From the simulator's ground-truth ODOMETRY: pose in local NED, velocity and rates in
    /// body FRD (PX4's convention for this message, `child_frame_id` = BODY_FRD), so the
    /// velocity is turned into NED here. `None` for a non-finite or zero quaternion.
    pub fn from_odometry(m: &ODOMETRY_DATA) -> Option<Self> {
        let [w, x, y, z] = m.q.map(f64::from);
        let q = Quaternion::new(w, x, y, z);
        if !(q.norm().is_finite() && q.norm() > 0.5) {
            return None;
        }
        let q = UnitQuaternion::from_quaternion(q);
        let v = |a: f32, b: f32, c: f32| Vector3::new(f64::from(a), f64::from(b), f64::from(c));
        let v_body = v(m.vx, m.vy, m.vz);
        let v_ned = if m.child_frame_id == mavlink_ext::airball::MavFrame::MAV_FRAME_BODY_FRD {
            q * v_body
        } else {
            v_body
        };
        Some(Self {
            time_us: m.time_usec,
            p_ned: v(m.x, m.y, m.z),
            v_ned,
            q_ned_frd: q,
            omega_frd: v(m.rollspeed, m.pitchspeed, m.yawspeed),
        })
    }

    /// From a truth-link message (`None` unless it is a usable ODOMETRY).
    pub fn from_message(msg: &MavMessage) -> Option<Self> {
        match msg {
            MavMessage::ODOMETRY(m) => Self::from_odometry(m),
            _ => None,
        }
    }
}

/// Assemble one row at mission time `t_s`: `reference` and `tracked` are in the autopilot's
/// local frame; the truth is moved into it by `frame_offset_ned` (local − sim, captured at the
/// hover point). Missing setpoint or rotor data become NaN.
pub fn build_row(
    t_s: f64,
    reference: &Reference,
    truth: &TruthSample,
    frame_offset_ned: &Vector3<f64>,
    tracked: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    actuators: Option<&Actuators>,
) -> LogRow {
    let nan3 = Vector3::repeat(f64::NAN);
    let (p_sp, q_sp) = match tracked {
        Some((p, q)) => (p, [q.w, q.i, q.j, q.k]),
        None => (nan3, [f64::NAN; 4]),
    };
    let nan6 = [f64::NAN; ROTORS];
    LogRow::from(&LogSample {
        t_s,
        p_ref_ned: reference.p_ned,
        q_ref_ned_frd: reference.q_ned_frd,
        p_ned: truth.p_ned + frame_offset_ned,
        v_ned: truth.v_ned,
        q_ned_frd: truth.q_ned_frd,
        omega_frd: truth.omega_frd,
        p_sp_ned: p_sp,
        q_sp_wxyz: q_sp,
        thrust_n: actuators.map_or(nan6, |a| a.thrust_n),
        rpm: actuators.map_or(nan6, |a| a.rpm),
        shaft_rad: actuators.map_or(nan6, |a| a.shaft_rad),
    })
}

/// Rows in memory and, when created on a file, in CSV (flushed every [`FLUSH_INTERVAL`]).
pub struct RunLog {
    writer: Option<LogWriter<File>>,
    rows: Vec<LogRow>,
    flush_interval: Duration,
    last_flush: Instant,
}

impl RunLog {
    /// Log to a CSV file (created, truncated) and memory.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, ReportError> {
        Ok(Self {
            writer: Some(LogWriter::create(path)?),
            ..Self::in_memory()
        })
    }

    /// Log to memory only.
    pub fn in_memory() -> Self {
        Self {
            writer: None,
            rows: Vec::new(),
            flush_interval: FLUSH_INTERVAL,
            last_flush: Instant::now(),
        }
    }

    /// The same log flushing itself every `interval` (`Duration::ZERO`: after every row).
    pub fn with_flush_interval(mut self, interval: Duration) -> Self {
        self.flush_interval = interval;
        self
    }

    /// Append a row; flushes when the interval is due.
    pub fn push(&mut self, row: LogRow) -> Result<(), ReportError> {
        if let Some(w) = self.writer.as_mut() {
            w.write(&row)?;
        }
        self.rows.push(row);
        if self.last_flush.elapsed() >= self.flush_interval {
            self.flush()?;
        }
        Ok(())
    }

    /// Write buffered rows to the file.
    pub fn flush(&mut self) -> Result<(), ReportError> {
        self.last_flush = Instant::now();
        match self.writer.as_mut() {
            Some(w) => w.flush(),
            None => Ok(()),
        }
    }

    /// Rows so far.
    pub fn rows(&self) -> &[LogRow] {
        &self.rows
    }

    /// Flush and hand the rows over.
    pub fn finish(mut self) -> Result<Vec<LogRow>, ReportError> {
        self.flush()?;
        Ok(std::mem::take(&mut self.rows))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::read_log;

    fn row(t_s: f64) -> LogRow {
        let truth = TruthSample {
            time_us: (t_s * 1e6) as u64,
            p_ned: Vector3::new(0.0, 0.0, -3.0),
            v_ned: Vector3::zeros(),
            q_ned_frd: UnitQuaternion::identity(),
            omega_frd: Vector3::zeros(),
        };
        let reference = Reference {
            t_s,
            segment: 0,
            p_ned: Vector3::new(0.0, 0.0, -3.0),
            v_ned: Vector3::zeros(),
            a_ned: Vector3::zeros(),
            q_ned_frd: UnitQuaternion::identity(),
            omega_frd: Vector3::zeros(),
            omega_dot_frd: Vector3::zeros(),
        };
        build_row(t_s, &reference, &truth, &Vector3::zeros(), None, None)
    }

    fn scratch(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("airball-runlog-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d.join("log.csv")
    }

    #[test]
    fn rows_reach_the_file_once_the_interval_is_due_without_a_caller_flush() {
        let path = scratch("interval");
        let t0 = std::time::Instant::now();
        let mut log = RunLog::create(&path)
            .expect("create")
            .with_flush_interval(Duration::from_millis(30));
        log.push(row(0.0)).expect("push");
        // Only judged when the push really came inside the interval (a preempted test thread
        // may reach it late, and then a flush is right).
        if t0.elapsed() < Duration::from_millis(30) {
            assert_eq!(
                std::fs::metadata(&path).expect("stat").len(),
                0,
                "flushed early"
            );
        }
        std::thread::sleep(Duration::from_millis(40));
        log.push(row(0.02)).expect("push");
        // Read while the log is still open, as after a kill: both rows, whole.
        let rows = read_log(&path).expect("read back");
        assert_eq!(
            rows.iter().map(|r| r.t_s).collect::<Vec<_>>(),
            vec![0.0, 0.02]
        );
        drop(log);
        let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
    }

    #[test]
    fn zero_interval_flushes_every_row() {
        let path = scratch("zero");
        let mut log = RunLog::create(&path)
            .expect("create")
            .with_flush_interval(Duration::ZERO);
        for k in 0..3 {
            log.push(row(f64::from(k) * 0.02)).expect("push");
            assert_eq!(read_log(&path).expect("read back").len(), k as usize + 1);
        }
        assert_eq!(log.finish().expect("finish").len(), 3);
        let _ = std::fs::remove_dir_all(path.parent().expect("dir"));
    }
}
