//! The native half of the bit-parity check (tests/golden_track): the fixed
//! tracking runs give the lines of `tests/golden_track/golden.txt`, which the
//! wasm32 build must give too (`tests/wasm_bindings.rs`). After an intended
//! change of the results, re-write the file with
//! `PROXYPOSE_BLESS=1 cargo test --release -p proxypose-solver --test bit_parity`.
#![cfg(not(target_arch = "wasm32"))]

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
