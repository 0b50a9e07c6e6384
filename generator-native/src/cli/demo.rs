//! `proxypose demo`: tracks the bundled example proxy video and scores it.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use proxypose_solver::{TrackFile, TrackerOptions};

use super::eval::{evaluate_track, print_table};
use super::track::{print_summary, track_and_write, Outputs};
use super::Flat;
use crate::gt::GroundTruth;
use crate::pipeline::{CameraSpec, TrackSettings};
use crate::video::write_atomic;

/// The example proxy video: 49 frames, 512x512, H.264 yuv420p, blurred and
/// noisy like a generated proxy (made by `cargo run -p proxypose --example
/// make_demo_asset`).
pub const DEMO_VIDEO: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/demo/proxy.mp4"
));
/// Ground truth of [`DEMO_VIDEO`].
pub const DEMO_GT: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/demo/gt.json"));

/// Arguments of `proxypose demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Folder for the outputs (created if missing): the example video
    /// (proxy.mp4) and its ground truth (gt.json), the track (track.json,
    /// track.csv, track.tum) and the overlay video (overlay.mp4).
    #[arg(long, value_name = "DIR", default_value = "proxypose-demo")]
    pub out: PathBuf,
}

pub(super) fn run(a: &DemoArgs) -> anyhow::Result<()> {
    let gt = GroundTruth::parse(DEMO_GT)
        .map_err(|e| anyhow::anyhow!("the bundled ground truth is broken: {e}"))?;
    if a.out.exists() && !a.out.is_dir() {
        anyhow::bail!("{}: exists and is not a folder", a.out.display());
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create the folder", a.out.display()))?;
    let video = a.out.join("proxy.mp4");
    let gt_path = a.out.join("gt.json");
    write_atomic(&video, DEMO_VIDEO).flat()?;
    write_atomic(&gt_path, DEMO_GT.as_bytes()).flat()?;

    let settings = TrackSettings {
        camera: CameraSpec::focal(gt.intrinsics.fx),
        query: gt.query,
        tracker: TrackerOptions::default(),
    };
    let (json, csv, tum, vis) = (
        a.out.join("track.json"),
        a.out.join("track.csv"),
        a.out.join("track.tum"),
        a.out.join("overlay.mp4"),
    );
    let outputs = Outputs {
        json: &json,
        csv: Some(&csv),
        tum: Some(&tum),
        vis: Some(&vis),
        timing: None,
    };
    let run = track_and_write(
        &video,
        &settings,
        &outputs,
        None,
        None,
        crate::pipeline::Parallel::default(),
        None,
    )?;
    print_summary(&run, &video);
    let e = evaluate_track(
        &TrackFile::from_result(&run.result),
        &gt,
        5.0,
        &json,
        &gt_path,
    )?;
    println!("metrics against the ground truth ({}):", gt_path.display());
    print_table(&e);
    println!("wrote {}", a.out.display());
    for p in [&json, &csv, &tum, &vis] {
        println!("  {}", p.display());
    }
    println!(
        "try: proxypose eval --pred {} --gt {}",
        json.display(),
        gt_path.display()
    );
    Ok(())
}
