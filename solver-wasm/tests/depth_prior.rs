//! Metric depth from a depth map (issue #19), on synthetic tracks with maps
//! made from their ground truth (tests/depth_seq): the map's scale makes the
//! track metric without any alignment, and a map that is wrong (20 % too
//! deep from the middle frame on, or wrong everywhere) leaves the track no
//! worse than without a map, for a 49-frame track and a chained one.
#[path = "chain_seq/mod.rs"]
mod chain_seq;
#[path = "depth_seq/mod.rs"]
mod depth_seq;
#[path = "synth_seq/mod.rs"]
mod synth_seq;

use chain_seq::{long_truth, run_chain};
use depth_seq::{depth_error, depth_maps, metric_ate_mm, MapSpec};
use proxypose_solver::chain::{chain_tracks_with_depth, ChainDepth};
use proxypose_solver::synth::Rng;
use proxypose_solver::track::{TrackResult, TrackerOptions};
use proxypose_solver::{DepthInfo, DepthMaps, DepthOptions, Intrinsics, Pose, TrackFile};
use synth_seq::{generate, track, Kind};

fn tracked(kind: Kind, seed: u64) -> (TrackResult, Vec<Pose>, Intrinsics) {
    let s = generate(kind, seed);
    (track(&s, TrackerOptions::default()), s.truth, s.intrinsics)
}

fn applied(track: &TrackResult, k: &Intrinsics, maps: &DepthMaps) -> (Vec<Pose>, DepthInfo) {
    let mut t = track.clone();
    let info = t
        .apply_depth(
            k,
            maps,
            &TrackerOptions::default(),
            &DepthOptions::default(),
        )
        .unwrap();
    (t.poses(), info)
}

/// Per-frame depth factors far from 1, as a map of another scene.
fn scrambled(k: &Intrinsics, truth: &[Pose], spec: &MapSpec, seed: u64) -> DepthMaps {
    let mut rng = Rng::new(seed);
    let scrambled: Vec<Pose> = truth
        .iter()
        .enumerate()
        .map(|(n, p)| {
            let f = if n == 0 {
                1.0
            } else {
                0.5 + 1.5 * rng.uniform()
            };
            Pose::new(p.r, p.t * f)
        })
        .collect();
    depth_maps(k, &scrambled, spec, seed)
}

#[test]
fn a_good_map_makes_the_track_metric_and_a_wrong_one_does_no_harm() {
    for (kind, seed) in [(Kind::Far, 3), (Kind::Diffusion, 5), (Kind::Clean, 8)] {
        let (track, truth, k) = tracked(kind, seed);
        let mut rng = Rng::new(seed ^ 0x19);
        let good = MapSpec::good(&mut rng);
        let none = depth_error(&track.poses(), &truth);

        let (poses, info) = applied(&track, &k, &depth_maps(&k, &truth, &good, seed));
        let mean_depth = truth.iter().map(|p| p.t.z).sum::<f64>() / truth.len() as f64;
        let ate = metric_ate_mm(&poses, info.scale_m, &truth, good.scale_m);
        eprintln!(
            "{} {seed}: scale {:.4} (true {:.4}), metric ATE {ate:.1} mm, depth error {:.3} % \
             -> {:.3} %, prior in {} of {} frames",
            kind.name(),
            info.scale_m,
            good.scale_m,
            100.0 * none,
            100.0 * depth_error(&poses, &truth),
            info.used,
            info.frames
        );
        // The scale is the map's at frame 1: its noise after the window
        // median and its bias there, a few per cent.
        assert!((info.scale_m / good.scale_m - 1.0).abs() < 0.04, "{info:?}");
        assert!(ate < 40.0 * mean_depth * good.scale_m, "{ate} mm");
        assert!(info.used > truth.len() / 2, "{info:?}");
        assert!(depth_error(&poses, &truth) <= 1.1 * none + 5e-4);

        // Wrong by 20 % from the middle on: no prior in that half (or none at
        // all: half the frames off make the map's typical error 10 %), and
        // the track is no worse than without a map.
        let wrong = MapSpec {
            wrong_from: Some((truth.len() / 2, 1.2)),
            ..good
        };
        let (poses, info) = applied(&track, &k, &depth_maps(&k, &truth, &wrong, seed));
        let err = depth_error(&poses, &truth);
        assert!(
            err <= 1.02 * none + 2e-4,
            "{}: {none} -> {err}",
            kind.name()
        );
        assert!(info.used <= truth.len() / 2 + 1, "{info:?}");
        assert!(info.warning.is_some());

        // Wrong in the last quarter only: the map is believed elsewhere, not
        // there.
        let late = MapSpec {
            wrong_from: Some((3 * truth.len() / 4, 1.2)),
            ..good
        };
        let (poses, info) = applied(&track, &k, &depth_maps(&k, &truth, &late, seed));
        let err = depth_error(&poses, &truth);
        assert!(
            err <= 1.02 * none + 2e-4,
            "{}: {none} -> {err}",
            kind.name()
        );
        assert!(info.used <= 3 * truth.len() / 4 + 1, "{info:?}");
        assert!(info.used > truth.len() / 2, "{info:?}");

        // Wrong everywhere after frame 1.
        let (poses, info) = applied(&track, &k, &scrambled(&k, &truth, &good, seed));
        let err = depth_error(&poses, &truth);
        assert!(
            err <= 1.02 * none + 2e-4,
            "{}: {none} -> {err}",
            kind.name()
        );
        assert!(info.used < truth.len() / 4, "{info:?}");
    }
}

#[test]
fn the_metric_document_is_in_metres_and_says_so() {
    let (mut track, truth, k) = tracked(Kind::Soft, 2);
    let spec = MapSpec::good(&mut Rng::new(2));
    let unitless = TrackFile::from_result(&track);
    let info = track
        .apply_depth(
            &k,
            &depth_maps(&k, &truth, &spec, 2),
            &TrackerOptions::default(),
            &DepthOptions {
                prior: false,
                ..DepthOptions::default()
            },
        )
        .unwrap();
    // Scale only: the poses are the unitless track's, times the scale.
    let mut doc = TrackFile::from_result(&track);
    assert_eq!(doc, unitless);
    doc.to_metric(info.clone()).unwrap();
    assert_eq!(doc.units.as_deref(), Some("m"));
    assert!((doc.cube_edge - unitless.cube_edge * info.scale_m).abs() < 1e-12);
    for (a, b) in doc.frames.iter().zip(&unitless.frames) {
        for i in 0..3 {
            assert!((a.t[i] - b.t[i] * info.scale_m).abs() < 1e-12);
        }
    }
    assert!(doc.to_metric(info).is_err(), "scaling twice");
    let text = proxypose_solver::track_json(&doc, None).unwrap();
    let back: TrackFile = serde_json::from_str(&text).unwrap();
    assert_eq!(back.units.as_deref(), Some("m"));
    assert_eq!(back.depth, doc.depth);
    // A unitless document says nothing of units.
    assert!(!proxypose_solver::track_json(&unitless, None)
        .unwrap()
        .contains("\"units\""));
}

#[test]
fn a_chained_track_is_no_worse_with_a_wrong_map() {
    let t = long_truth(Kind::Soft, 4, 145);
    let opts = TrackerOptions::default();
    let (runs, plain) = run_chain(&t, &opts);
    let windows: Vec<TrackResult> = runs.iter().map(|r| r.track.clone()).collect();
    let k = t.intrinsics;
    let none = depth_error(&plain.poses(), &t.truth);
    let good = MapSpec::good(&mut Rng::new(4));
    let chain = |maps: &DepthMaps| {
        let d = ChainDepth {
            maps,
            camera: k,
            options: DepthOptions::default(),
        };
        chain_tracks_with_depth(&windows, &opts, Some(d)).unwrap()
    };
    let c = chain(&depth_maps(&k, &t.truth, &good, 4));
    let info = c.depth.clone().unwrap();
    let with = depth_error(&c.poses(), &t.truth);
    eprintln!(
        "chained 145: depth error {:.3} % -> {:.3} %, prior in {} of {} frames",
        100.0 * none,
        100.0 * with,
        info.used,
        info.frames
    );
    assert!(with <= 1.1 * none + 5e-4);
    assert!((info.scale_m / good.scale_m - 1.0).abs() < 0.04, "{info:?}");
    let doc = c.document();
    assert_eq!(doc.units.as_deref(), Some("m"));
    assert!(doc.chain.is_some());

    let wrong = MapSpec {
        wrong_from: Some((t.truth.len() / 2, 1.2)),
        ..good
    };
    let c = chain(&depth_maps(&k, &t.truth, &wrong, 4));
    let err = depth_error(&c.poses(), &t.truth);
    assert!(err <= 1.02 * none + 2e-4, "{none} -> {err}");
    // Another frame count: one error, no track.
    let short = depth_maps(&k, &t.truth[..100], &good, 4);
    let d = ChainDepth {
        maps: &short,
        camera: k,
        options: DepthOptions::default(),
    };
    let e = chain_tracks_with_depth(&windows, &opts, Some(d)).unwrap_err();
    assert!(e.to_string().contains("100 frames"), "{e}");
}
