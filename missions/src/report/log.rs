//! The run-log CSV schema: one row per logged instant, flat columns with units in their names.
//!
//! Columns, in order (`t_s` = mission time, 0 at the start of segment 0; all positions in the
//! autopilot's local NED frame, i.e. the mission reference *plus* the hover-point origin):
//!
//! | columns | meaning |
//! |---|---|
//! | `t_s` | mission time [s] |
//! | `ref_x_m ref_y_m ref_z_m`, `ref_qw ref_qx ref_qy ref_qz` | mission reference pose |
//! | `x_m y_m z_m`, `vx_mps vy_mps vz_mps` | ground-truth position, velocity (NED) |
//! | `qw qx qy qz`, `p_radps q_radps r_radps` | ground-truth attitude (FRD → NED), body rate (FRD) |
//! | `sp_x_m sp_y_m sp_z_m`, `sp_qw sp_qx sp_qy sp_qz` | setpoint the autopilot is tracking (`NaN` if unknown) |
//! | `thrust_1_n … thrust_6_n` | rotor thrust [N], rotors numbered as DESIGN §2 |
//! | `rpm_1 … rpm_6` | rotor speed [RPM] |
//! | `shaft_1_rad … shaft_6_rad` | shaft angle δ_i [rad], continuous (travel ±2π) |

use std::io::{Read, Write};
use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::ReportError;

/// Number of rotors in the log.
pub const ROTORS: usize = 6;

/// One CSV row (flat, so the header names every column).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    /// Mission time [s].
    pub t_s: f64,
    /// Reference north [m].
    pub ref_x_m: f64,
    /// Reference east [m].
    pub ref_y_m: f64,
    /// Reference down [m].
    pub ref_z_m: f64,
    /// Reference attitude w.
    pub ref_qw: f64,
    /// Reference attitude x.
    pub ref_qx: f64,
    /// Reference attitude y.
    pub ref_qy: f64,
    /// Reference attitude z.
    pub ref_qz: f64,
    /// True north [m].
    pub x_m: f64,
    /// True east [m].
    pub y_m: f64,
    /// True down [m].
    pub z_m: f64,
    /// True north velocity [m/s].
    pub vx_mps: f64,
    /// True east velocity [m/s].
    pub vy_mps: f64,
    /// True down velocity [m/s].
    pub vz_mps: f64,
    /// True attitude w (FRD → NED).
    pub qw: f64,
    /// True attitude x.
    pub qx: f64,
    /// True attitude y.
    pub qy: f64,
    /// True attitude z.
    pub qz: f64,
    /// True roll rate [rad/s], FRD x.
    pub p_radps: f64,
    /// True pitch rate [rad/s], FRD y.
    pub q_radps: f64,
    /// True yaw rate [rad/s], FRD z.
    pub r_radps: f64,
    /// Setpoint north [m].
    pub sp_x_m: f64,
    /// Setpoint east [m].
    pub sp_y_m: f64,
    /// Setpoint down [m].
    pub sp_z_m: f64,
    /// Setpoint attitude w.
    pub sp_qw: f64,
    /// Setpoint attitude x.
    pub sp_qx: f64,
    /// Setpoint attitude y.
    pub sp_qy: f64,
    /// Setpoint attitude z.
    pub sp_qz: f64,
    /// Rotor 1 thrust [N].
    pub thrust_1_n: f64,
    /// Rotor 2 thrust [N].
    pub thrust_2_n: f64,
    /// Rotor 3 thrust [N].
    pub thrust_3_n: f64,
    /// Rotor 4 thrust [N].
    pub thrust_4_n: f64,
    /// Rotor 5 thrust [N].
    pub thrust_5_n: f64,
    /// Rotor 6 thrust [N].
    pub thrust_6_n: f64,
    /// Rotor 1 speed [RPM].
    pub rpm_1: f64,
    /// Rotor 2 speed [RPM].
    pub rpm_2: f64,
    /// Rotor 3 speed [RPM].
    pub rpm_3: f64,
    /// Rotor 4 speed [RPM].
    pub rpm_4: f64,
    /// Rotor 5 speed [RPM].
    pub rpm_5: f64,
    /// Rotor 6 speed [RPM].
    pub rpm_6: f64,
    /// Shaft 1 angle [rad].
    pub shaft_1_rad: f64,
    /// Shaft 2 angle [rad].
    pub shaft_2_rad: f64,
    /// Shaft 3 angle [rad].
    pub shaft_3_rad: f64,
    /// Shaft 4 angle [rad].
    pub shaft_4_rad: f64,
    /// Shaft 5 angle [rad].
    pub shaft_5_rad: f64,
    /// Shaft 6 angle [rad].
    pub shaft_6_rad: f64,
}

/// The same data with typed vectors and quaternions (what code builds and reads).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogSample {
    /// Mission time [s].
    pub t_s: f64,
    /// Reference position [m], NED.
    pub p_ref_ned: Vector3<f64>,
    /// Reference attitude, FRD → NED.
    pub q_ref_ned_frd: UnitQuaternion<f64>,
    /// True position [m], NED.
    pub p_ned: Vector3<f64>,
    /// True velocity [m/s], NED.
    pub v_ned: Vector3<f64>,
    /// True attitude, FRD → NED.
    pub q_ned_frd: UnitQuaternion<f64>,
    /// True body rate [rad/s], FRD.
    pub omega_frd: Vector3<f64>,
    /// Tracked setpoint position [m], NED (NaN if unknown).
    pub p_sp_ned: Vector3<f64>,
    /// Tracked setpoint attitude as raw `[w, x, y, z]` (NaN if unknown).
    pub q_sp_wxyz: [f64; 4],
    /// Rotor thrust [N].
    pub thrust_n: [f64; ROTORS],
    /// Rotor speed [RPM].
    pub rpm: [f64; ROTORS],
    /// Shaft angle [rad].
    pub shaft_rad: [f64; ROTORS],
}

fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// A unit quaternion from logged components, `None` if not finite or near zero.
pub fn quat_from_wxyz(w: f64, x: f64, y: f64, z: f64) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    (n.is_finite() && n > 1e-6).then(|| UnitQuaternion::from_quaternion(q))
}

impl From<&LogSample> for LogRow {
    fn from(s: &LogSample) -> Self {
        let [rw, rx, ry, rz] = wxyz(&s.q_ref_ned_frd);
        let [qw, qx, qy, qz] = wxyz(&s.q_ned_frd);
        let [sw, sx, sy, sz] = s.q_sp_wxyz;
        let (f, n, d) = (s.thrust_n, s.rpm, s.shaft_rad);
        LogRow {
            t_s: s.t_s,
            ref_x_m: s.p_ref_ned.x,
            ref_y_m: s.p_ref_ned.y,
            ref_z_m: s.p_ref_ned.z,
            ref_qw: rw,
            ref_qx: rx,
            ref_qy: ry,
            ref_qz: rz,
            x_m: s.p_ned.x,
            y_m: s.p_ned.y,
            z_m: s.p_ned.z,
            vx_mps: s.v_ned.x,
            vy_mps: s.v_ned.y,
            vz_mps: s.v_ned.z,
            qw,
            qx,
            qy,
            qz,
            p_radps: s.omega_frd.x,
            q_radps: s.omega_frd.y,
            r_radps: s.omega_frd.z,
            sp_x_m: s.p_sp_ned.x,
            sp_y_m: s.p_sp_ned.y,
            sp_z_m: s.p_sp_ned.z,
            sp_qw: sw,
            sp_qx: sx,
            sp_qy: sy,
            sp_qz: sz,
            thrust_1_n: f[0],
            thrust_2_n: f[1],
            thrust_3_n: f[2],
            thrust_4_n: f[3],
            thrust_5_n: f[4],
            thrust_6_n: f[5],
            rpm_1: n[0],
            rpm_2: n[1],
            rpm_3: n[2],
            rpm_4: n[3],
            rpm_5: n[4],
            rpm_6: n[5],
            shaft_1_rad: d[0],
            shaft_2_rad: d[1],
            shaft_3_rad: d[2],
            shaft_4_rad: d[3],
            shaft_5_rad: d[4],
            shaft_6_rad: d[5],
        }
    }
}

impl LogRow {
    /// Typed view; `None` when the reference or true attitude is not a valid quaternion
    /// (such rows are counted and skipped by the report, never a crash).
    pub fn sample(&self) -> Option<LogSample> {
        Some(LogSample {
            t_s: self.t_s,
            p_ref_ned: Vector3::new(self.ref_x_m, self.ref_y_m, self.ref_z_m),
            q_ref_ned_frd: quat_from_wxyz(self.ref_qw, self.ref_qx, self.ref_qy, self.ref_qz)?,
            p_ned: Vector3::new(self.x_m, self.y_m, self.z_m),
            v_ned: Vector3::new(self.vx_mps, self.vy_mps, self.vz_mps),
            q_ned_frd: quat_from_wxyz(self.qw, self.qx, self.qy, self.qz)?,
            omega_frd: Vector3::new(self.p_radps, self.q_radps, self.r_radps),
            p_sp_ned: Vector3::new(self.sp_x_m, self.sp_y_m, self.sp_z_m),
            q_sp_wxyz: [self.sp_qw, self.sp_qx, self.sp_qy, self.sp_qz],
            thrust_n: self.thrust_n(),
            rpm: self.rpm(),
            shaft_rad: self.shaft_rad(),
        })
    }

    /// Rotor thrusts [N], rotor 1 first.
    pub fn thrust_n(&self) -> [f64; ROTORS] {
        [
            self.thrust_1_n,
            self.thrust_2_n,
            self.thrust_3_n,
            self.thrust_4_n,
            self.thrust_5_n,
            self.thrust_6_n,
        ]
    }

    /// Rotor speeds [RPM], rotor 1 first.
    pub fn rpm(&self) -> [f64; ROTORS] {
        [
            self.rpm_1, self.rpm_2, self.rpm_3, self.rpm_4, self.rpm_5, self.rpm_6,
        ]
    }

    /// Shaft angles [rad], rotor 1 first.
    pub fn shaft_rad(&self) -> [f64; ROTORS] {
        [
            self.shaft_1_rad,
            self.shaft_2_rad,
            self.shaft_3_rad,
            self.shaft_4_rad,
            self.shaft_5_rad,
            self.shaft_6_rad,
        ]
    }
}

/// Streams rows to a CSV file (header first); flushes on [`LogWriter::flush`] and on drop.
pub struct LogWriter<W: Write> {
    inner: csv::Writer<W>,
}

impl LogWriter<std::fs::File> {
    /// Create (truncate) a log file.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, ReportError> {
        let path = path.as_ref();
        let file = std::fs::File::create(path).map_err(|source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self::new(file))
    }
}

impl<W: Write> LogWriter<W> {
    /// Wrap any writer.
    pub fn new(writer: W) -> Self {
        Self {
            inner: csv::Writer::from_writer(writer),
        }
    }

    /// Append one row.
    pub fn write(&mut self, row: &LogRow) -> Result<(), ReportError> {
        self.inner.serialize(row).map_err(ReportError::Csv)
    }

    /// Flush buffered rows to the writer.
    pub fn flush(&mut self) -> Result<(), ReportError> {
        self.inner.flush().map_err(|source| ReportError::Io {
            path: "<log>".into(),
            source,
        })
    }
}

/// Read every row of a log file.
pub fn read_log(path: impl AsRef<Path>) -> Result<Vec<LogRow>, ReportError> {
    let path = path.as_ref();
    let file = std::fs::File::open(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_log_from(file)
}

/// Read every row from any reader (CSV with the header above).
pub fn read_log_from(reader: impl Read) -> Result<Vec<LogRow>, ReportError> {
    csv::Reader::from_reader(reader)
        .deserialize()
        .collect::<Result<Vec<LogRow>, _>>()
        .map_err(ReportError::Csv)
}
