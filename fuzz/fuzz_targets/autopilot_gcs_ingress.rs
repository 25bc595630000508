//! The autopilot's MAVLink GCS/API ingress: datagrams into `GcsCore::receive_datagram` on both
//! links, polls, telemetry and a liveness probe (`autopilot::link::fuzzing::gcs_ingress`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    autopilot::link::fuzzing::gcs_ingress(data);
});
