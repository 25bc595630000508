//! A fake plant for the plant-link tests: writes lockstep frames, reads the autopilot's replies.

#![allow(dead_code)]

use std::io::{Read, Write};

use autopilot::plant::Home;
use autopilot::plant::convert::sensor_bits;
use mavlink_ext::airball::{
    AIRBALL_ACTUATOR_STATUS_DATA, HIL_GPS_DATA, HIL_SENSOR_DATA, MavFrame, MavMessage,
    ODOMETRY_DATA,
};
use mavlink_ext::{MavHeader, MavlinkReader, write_v2_msg};

/// The simulator's MAVLink identity (PX4's simulator interface uses component 200).
pub const SIM_HEADER: MavHeader = MavHeader {
    system_id: 1,
    component_id: 200,
    sequence: 0,
};

/// Serialise one message as MAVLink 2.
pub fn frame_bytes(msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    write_v2_msg(&mut v, SIM_HEADER, msg).expect("serialise");
    v
}

/// A HIL_SENSOR at `time_us`, level at rest, with optional mag and baro groups.
pub fn hil_sensor(time_us: u64, mag: bool, baro: bool) -> MavMessage {
    MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
        time_usec: time_us,
        xacc: 0.01,
        yacc: -0.02,
        zacc: -9.81,
        xgyro: 0.001,
        ygyro: -0.002,
        zgyro: 0.003,
        xmag: 0.21,
        ymag: -0.02,
        zmag: 0.42,
        abs_pressure: 1012.0,
        pressure_alt: 11.5,
        temperature: 25.0,
        fields_updated: sensor_bits(mag, baro),
        id: 0,
        ..Default::default()
    })
}

/// HIL_GPS about 1 m north and 2 m east of home, 1 m up, moving north at 0.5 m/s.
pub fn hil_gps(home: &Home) -> MavMessage {
    let (lat, lon, alt) = home.to_geodetic(&nalgebra::Vector3::new(1.0, 2.0, -1.0));
    MavMessage::HIL_GPS(HIL_GPS_DATA {
        time_usec: 1_700_000_000_000_000,
        fix_type: 3,
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: (alt * 1e3).round() as i32,
        eph: 30,
        epv: 50,
        vel: 50,
        vn: 50,
        cog: 0,
        satellites_visible: 12,
        ..Default::default()
    })
}

/// A mocap ODOMETRY measured at `time_us` at (0.1, -0.2, -0.3) m, yawed 90°.
pub fn odometry(time_us: u64) -> MavMessage {
    let h = std::f32::consts::FRAC_1_SQRT_2;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: time_us,
        x: 0.1,
        y: -0.2,
        z: -0.3,
        q: [h, 0.0, 0.0, h],
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        ..Default::default()
    })
}

/// Actuator status with rotor i at 1000·(i+1) rpm and shaft angle 0.1·i rad.
pub fn actuator_status(time_us: u64) -> MavMessage {
    let mut m = AIRBALL_ACTUATOR_STATUS_DATA {
        time_usec: time_us,
        ..Default::default()
    };
    for i in 0..6 {
        m.rpm_meas[i] = 1000.0 * (i as f32 + 1.0);
        m.shaft_meas[i] = 0.1 * i as f32;
    }
    MavMessage::AIRBALL_ACTUATOR_STATUS(m)
}

/// A full lockstep frame as the simulator writes it (one write).
pub fn full_frame(home: &Home, time_us: u64) -> Vec<u8> {
    let mut v = frame_bytes(&hil_gps(home));
    v.extend(frame_bytes(&odometry(time_us - 10_000)));
    v.extend(frame_bytes(&actuator_status(time_us)));
    v.extend(frame_bytes(&hil_sensor(time_us, true, true)));
    v
}

/// Read messages until one matches, returning it (panics on EOF).
pub fn read_until<R: Read>(
    reader: &mut MavlinkReader<R>,
    mut pick: impl FnMut(&MavMessage) -> bool,
) -> MavMessage {
    loop {
        let (_, m) = reader
            .read_any_message::<MavMessage>()
            .expect("read from autopilot");
        if pick(&m) {
            return m;
        }
    }
}

/// Write all bytes and flush.
pub fn send<W: Write>(w: &mut W, bytes: &[u8]) {
    w.write_all(bytes).expect("write");
    w.flush().expect("flush");
}
