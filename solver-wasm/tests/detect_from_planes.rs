//! Detection from a decoder's planes converts only the blocks where a face
//! can be ([`Detector::detect_yuv420`]); it must find exactly the quads that
//! detection on the whole frame's conversion finds, on every kind of
//! synthetic damage (dark textured backgrounds, ringing, chroma bleed,
//! motion blur, low resolution, ...), with the detector the tracker
//! calibrates on frame 1, and frame 1 itself must calibrate it as its whole
//! conversion does.

mod synth_seq;

use proxypose_solver::synth::rgb_to_i420;
use proxypose_solver::{CameraSpec, RgbImage, TrackSession, TrackSettings, Yuv420Ref, YuvColour};
use synth_seq::{generate, Kind};

#[test]
fn planes_give_the_quads_of_the_whole_conversion() {
    let mut converted = 0.0;
    let mut frames = 0usize;
    let kinds = Kind::ALL.iter().chain(Kind::HARD.iter());
    for (n, &kind) in kinds.enumerate() {
        let s = generate(kind, 100 + n as u64);
        let (w, h) = (s.intrinsics.width, s.intrinsics.height);
        let settings = TrackSettings {
            camera: CameraSpec::fov(45.0),
            query: Some(s.query),
            ..Default::default()
        };
        // Frame 1 calibrates the detector (the silhouette shift) that the
        // later frames are detected with.
        let mut session = TrackSession::new(w, h, &settings).unwrap();
        let planes: Vec<Vec<u8>> = s.frames.iter().map(rgb_to_i420).collect();
        let first = Yuv420Ref::packed(w, h, &planes[0], YuvColour::default()).unwrap();
        let report = session.push_yuv420(&first, 0).unwrap();
        // Frame 1 too converts only where a face can be, and calibrates as
        // its whole conversion does.
        let mut from_rgb = TrackSession::new(w, h, &settings).unwrap();
        let expected = from_rgb.push(&first.to_rgb().as_frame()).unwrap();
        assert_eq!(
            format!("{report:?}"),
            format!("{expected:?}"),
            "{} frame 1",
            kind.name()
        );
        // The detector calibrated on frame 1's whole conversion, on whole
        // conversions, against the one calibrated on its planes, on planes.
        let mut whole = from_rgb.frame_detector().unwrap();
        let mut partial = session.frame_detector().unwrap();
        let mut full = RgbImage::new(1, 1);
        let before = converted;
        for (i, p) in planes.iter().enumerate().skip(1) {
            let f = Yuv420Ref::packed(w, h, p, YuvColour::default()).unwrap();
            f.to_rgb_into(&mut full);
            let a = whole.detect(&full.as_frame());
            let b = partial.detect_yuv420(&f);
            // Debug text: every f64 printed shortest round-trip, so equal
            // text is equal bits (and NaN, which `==` refuses, compares).
            assert_eq!(
                format!("{:?}", a.quads()),
                format!("{:?}", b.quads()),
                "{} frame {i}",
                kind.name()
            );
            converted += partial.converted_fraction();
            frames += 1;
        }
        println!(
            "{}: {:.1}% converted",
            kind.name(),
            100.0 * (converted - before) / (s.frames.len() - 1) as f64
        );
    }
    let mean = converted / frames as f64;
    println!("{frames} frames, {:.1}% of pixels converted", 100.0 * mean);
    assert!(
        mean < 0.6,
        "the dark background is mostly left unconverted: {mean}"
    );
}
