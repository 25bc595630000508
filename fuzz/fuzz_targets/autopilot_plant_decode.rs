//! The autopilot's plant link decoding: the simulator → autopilot stream through
//! `mavlink_core`'s reader and `autopilot::plant::convert` (`autopilot::link::fuzzing::plant_decode`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    autopilot::link::fuzzing::plant_decode(data);
});
