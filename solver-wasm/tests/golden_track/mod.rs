//! A fixed tracking run whose results must be bit for bit the same from the
//! native build (the command line) and the wasm32 build (the page), as the
//! project promises for identical pixels: seeded synthetic proxies
//! (tests/synth_seq) pushed as I420 planes through a [`TrackSession`] with
//! the CLI's default settings, then written as the track file, CSV and TUM.
//!
//! Each run is summarised as lines `<what> <case> [<frame>] <FNV-1a hash>`:
//! the pixels pushed, every frame of the track document (its JSON, whose
//! shortest round-trip numbers are one-to-one with the f64 bits), the whole
//! document, the CSV and the TUM text. `golden.txt` holds the lines of the
//! native build; `tests/bit_parity.rs` checks them natively (and re-writes
//! the file with `PROXYPOSE_BLESS=1` after an intended change of the
//! results), `tests/wasm_bindings.rs` in WebAssembly, so that a divergence
//! of the two builds fails without a browser.
#![allow(dead_code)]

use proxypose_solver::synth::rgb_to_i420;
use proxypose_solver::{
    track_csv, track_tum, CameraSpec, FrameRate, TrackFile, TrackSession, TrackSettings, Yuv420Ref,
    YuvColour,
};

use super::synth_seq::{generate, Kind};

/// The native build's lines.
pub const GOLDEN: &str = include_str!("golden.txt");

/// The cases: a degraded, wobbling proxy and one with faded (predicted)
/// frames, with their seeds.
pub const CASES: [(Kind, u64); 2] = [(Kind::Diffusion, 7), (Kind::Dropout, 11)];

/// FNV-1a, 64 bits.
pub fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// One case's track document and its summary lines.
pub struct Run {
    pub name: String,
    pub file: TrackFile,
    pub lines: Vec<String>,
}

/// Tracks one case as the command line does (the page calls the same
/// session) and summarises it.
pub fn run(kind: Kind, seed: u64) -> Run {
    let s = generate(kind, seed);
    let name = format!("{}-{seed}", kind.name());
    let settings = TrackSettings {
        camera: CameraSpec::fov(45.0),
        query: Some(s.query),
        ..Default::default()
    };
    let (w, h) = (s.intrinsics.width, s.intrinsics.height);
    let mut session = TrackSession::new(w, h, &settings).unwrap();
    let mut pixels = Vec::new();
    for f in &s.frames {
        let planes = rgb_to_i420(f);
        let yuv = Yuv420Ref::packed(w, h, &planes, YuvColour::default()).unwrap();
        session.push_yuv420(&yuv, 0).unwrap();
        pixels.extend_from_slice(&fnv(&planes).to_le_bytes());
    }
    let file = TrackFile::from_result(session.finish().unwrap());
    let mut lines = vec![format!("pixels {name} {:016x}", fnv(&pixels))];
    for f in &file.frames {
        let text = serde_json::to_string(f).unwrap();
        lines.push(format!(
            "frame {name} {} {:016x}",
            f.index,
            fnv(text.as_bytes())
        ));
    }
    let doc = serde_json::to_string(&file).unwrap();
    lines.push(format!("file {name} {:016x}", fnv(doc.as_bytes())));
    let csv = track_csv(&file);
    lines.push(format!("csv {name} {:016x}", fnv(csv.as_bytes())));
    let tum = track_tum(&file, FrameRate::DEFAULT);
    lines.push(format!("tum {name} {:016x}", fnv(tum.as_bytes())));
    Run { name, file, lines }
}

/// Every case, in order.
pub fn run_all() -> Vec<Run> {
    CASES.iter().map(|&(k, s)| run(k, s)).collect()
}

/// The golden file's text for `runs`.
pub fn golden_text(runs: &[Run]) -> String {
    let mut s = String::from(
        "# tests/golden_track: the native build's results; the wasm32 build must give the same.\n",
    );
    for r in runs {
        for l in &r.lines {
            s.push_str(l);
            s.push('\n');
        }
    }
    s
}

/// `Ok` when `runs` give the golden lines; else a report of the lines that
/// differ, with the full JSON of the first frames that differ (to diff
/// against the other build's).
pub fn check(runs: &[Run]) -> Result<(), String> {
    let want: Vec<&str> = GOLDEN.lines().filter(|l| !l.starts_with('#')).collect();
    let got: Vec<&String> = runs.iter().flat_map(|r| &r.lines).collect();
    let mut report = String::new();
    let mut shown = 0;
    if want.len() != got.len() {
        report += &format!("{} lines, the golden file has {}\n", got.len(), want.len());
    }
    for (g, w) in got.iter().zip(&want) {
        if g.as_str() == *w {
            continue;
        }
        report += &format!("got  {g}\nwant {w}\n");
        let parts: Vec<&str> = g.split(' ').collect();
        if parts[0] == "frame" && shown < 3 {
            shown += 1;
            let run = runs.iter().find(|r| r.name == parts[1]).unwrap();
            let i: usize = parts[2].parse().unwrap();
            report += &format!(
                "  {}\n",
                serde_json::to_string(&run.file.frames[i]).unwrap()
            );
        }
    }
    if report.is_empty() {
        Ok(())
    } else {
        Err(report)
    }
}
