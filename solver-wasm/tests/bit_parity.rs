//! The native half of the bit-parity checks (tests/golden_track,
//! tests/golden_rgb): the fixed tracking runs and conversions give the lines
//! of their `golden.txt`, which the wasm32 builds must give too
//! (`tests/wasm_bindings.rs`). After an intended change of the results,
//! re-write the files with
//! `PROXYPOSE_BLESS=1 cargo test --release -p proxypose-solver --test bit_parity`.
#![cfg(not(target_arch = "wasm32"))]

mod golden_rgb;
mod golden_track;
mod synth_seq;

#[test]
fn tracks_match_the_golden_bits() {
    let runs = golden_track::run_all();
    if std::env::var_os("PROXYPOSE_BLESS").is_some() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden_track/golden.txt");
        std::fs::write(path, golden_track::golden_text(&runs)).unwrap();
        return;
    }
    if let Err(report) = golden_track::check(&runs) {
        panic!(
            "the track differs from tests/golden_track/golden.txt (re-write it with \
             PROXYPOSE_BLESS=1 after an intended change, and check the wasm32 build \
             gives the same):\n{report}"
        );
    }
}

#[test]
fn conversions_match_the_golden_bits() {
    let lines = golden_rgb::lines();
    if std::env::var_os("PROXYPOSE_BLESS").is_some() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden_rgb/golden.txt");
        std::fs::write(path, golden_rgb::golden_text(&lines)).unwrap();
        return;
    }
    if let Err(report) = golden_rgb::check(&lines) {
        panic!(
            "the conversion differs from tests/golden_rgb/golden.txt (re-write it with \
             PROXYPOSE_BLESS=1 after an intended change, and check the wasm32 builds \
             give the same):\n{report}"
        );
    }
}
