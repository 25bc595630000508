//! The simulator's HIL link ingress: a TCP byte stream into the server's frame parser and
//! `HilIngress`, stepping a real simulator (`sitl::server::ingress::fuzz_hil`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    sitl::server::ingress::fuzz_hil(data);
});
