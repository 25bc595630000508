//! The run log: ground truth, reference, tracked setpoint and rotor state combined into
//! [`LogRow`]s, streamed to CSV (flushed regularly, so a killed run's log reads up to the kill)
//! and kept in memory for the report.

use std::fs::File;
use std::path::Path;

use mavlink_ext::airball::{MavMessage, ODOMETRY_DATA};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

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

/// Rows in memory and, when created on a file, in CSV.
pub struct RunLog {
    writer: Option<LogWriter<File>>,
    rows: Vec<LogRow>,
}

impl RunLog {
    /// Log to a CSV file (created, truncated) and memory.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, ReportError> {
        Ok(Self {
            writer: Some(LogWriter::create(path)?),
            rows: Vec::new(),
        })
    }

    /// Log to memory only.
    pub fn in_memory() -> Self {
        Self {
            writer: None,
            rows: Vec::new(),
        }
    }

    /// Append a row.
    pub fn push(&mut self, row: LogRow) -> Result<(), ReportError> {
        if let Some(w) = self.writer.as_mut() {
            w.write(&row)?;
        }
        self.rows.push(row);
        Ok(())
    }

    /// Write buffered rows to the file.
    pub fn flush(&mut self) -> Result<(), ReportError> {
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
