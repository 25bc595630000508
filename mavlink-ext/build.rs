//! Generates the Air-Ball dialect from the vendored XML (no network, no git).
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let manifest =
        PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let defs = manifest.join("message_definitions");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let xml = defs.join("airball.xml");
    match mavlink_bindgen::generate(mavlink_bindgen::XmlDefinitions::Files(vec![xml]), &out) {
        Ok(result) => {
            mavlink_bindgen::emit_cargo_build_messages(&result);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("mavlink-bindgen failed on {}: {e}", defs.display());
            ExitCode::FAILURE
        }
    }
}
