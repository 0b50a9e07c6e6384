//! Metric scale and a robust depth prior from per-frame depth maps (a Depth
//! Anything 3 result, or any metric depth in metres): docs/depth.md.
//!
//! A proxy cube starts at unit depth (docs/conventions.md), so a track is
//! known up to one scale. The map's depth of the tracked point (the cube
//! centre, projected) in frame 1 is that scale in metres per scene unit:
//! `s = D_1 / t_1.z` (a median with the next few frames,
//! [`DepthOptions::scale_frames`]). The map's depth in every later frame,
//! `d_n = D_n / s`, is a soft prior on the track's depth `t_n.z` in the
//! smoother ([`DepthTerm`]), used only where the map agrees with the track
//! within what the map's noise and the track's own uncertainty allow, so
//! that a wrong map leaves the track as it was rather than pulling it away;
//! the frames that agree also refine `s`, the one unknown the corners
//! cannot see.
//!
//! Everything here is shell-independent: a shell reads the file and hands
//! over the array ([`DepthMaps::new`]), the camera of the video the map was
//! made from, and the track.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::error::SolveError;
use crate::frame::FrameStatus;
use crate::math;
use crate::pose::Pose;
use crate::refine::DepthTerm;
use crate::track::{TrackResult, TrackerOptions};

/// Per-frame depth maps, metres, `frames × height × width` row-major: values
/// that are not finite or not positive are holes.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMaps {
    frames: usize,
    width: usize,
    height: usize,
    data: Vec<f32>,
}

/// Whether a map value is a depth (finite and positive) rather than a hole.
fn is_depth(v: f32) -> bool {
    v.is_finite() && v > 0.0
}

impl DepthMaps {
    /// The maps of an `(N, H, W)` array. Errors: a shape that does not match
    /// the data, an empty array, or no valid depth anywhere (all NaN, zero or
    /// negative), since such a map can neither scale nor constrain a track.
    pub fn new(
        frames: usize,
        height: usize,
        width: usize,
        data: Vec<f32>,
    ) -> Result<Self, SolveError> {
        if frames == 0 || height == 0 || width == 0 {
            return Err(SolveError::InvalidInput(format!(
                "depth maps of shape [{frames}, {height}, {width}] are empty"
            )));
        }
        if data.len() != frames * height * width {
            return Err(SolveError::InvalidInput(format!(
                "depth maps of shape [{frames}, {height}, {width}] need {} values, got {}",
                frames * height * width,
                data.len()
            )));
        }
        if !data.iter().any(|&v| is_depth(v)) {
            return Err(SolveError::InvalidInput(
                "the depth maps hold no valid depth (every value is NaN, infinite, zero or \
                 negative)"
                    .into(),
            ));
        }
        Ok(DepthMaps {
            frames,
            width,
            height,
            data,
        })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Frames `first..first + count` of these maps: the part of a whole
    /// video's maps that a clip starting at `first` sees. Errors when the
    /// maps do not hold them all, or they hold no valid depth.
    pub fn frames_range(&self, first: usize, count: usize) -> Result<DepthMaps, SolveError> {
        if first + count > self.frames || count == 0 {
            return Err(SolveError::InvalidInput(format!(
                "the depth maps have {} frames, frames {first} to {} were asked for",
                self.frames,
                (first + count).saturating_sub(1)
            )));
        }
        let plane = self.width * self.height;
        DepthMaps::new(
            count,
            self.height,
            self.width,
            self.data[first * plane..(first + count) * plane].to_vec(),
        )
    }

    /// `(width, height)` of one map, px.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The depth at `pixel` of a `video` = `(width, height)` frame `frame`, m:
    /// the median of the valid values in the `(2r + 1)²` window of map pixels
    /// around the map pixel `(u · w / W, v · h / H)`, `None` when fewer than
    /// `min_valid` of the window's pixels are valid or the point is off the
    /// map.
    ///
    /// The pixel rule is the one DA3's intrinsics follow (each axis scaled by
    /// the ratio of the sizes, no half-pixel term), so a map at DA3's
    /// processed size lands where its intrinsics say; the median because a
    /// map's errors at object edges and holes are outliers, not noise.
    pub fn sample(
        &self,
        frame: usize,
        video: (u32, u32),
        pixel: Vector2<f64>,
        radius: usize,
        min_valid: f64,
    ) -> Option<f64> {
        if frame >= self.frames || video.0 == 0 || video.1 == 0 {
            return None;
        }
        let x = pixel.x * self.width as f64 / f64::from(video.0);
        let y = pixel.y * self.height as f64 / f64::from(video.1);
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let (xc, yc) = (x.round(), y.round());
        if xc < 0.0 || yc < 0.0 || xc >= self.width as f64 || yc >= self.height as f64 {
            return None;
        }
        let (xc, yc) = (xc as usize, yc as usize);
        let plane = &self.data[frame * self.width * self.height..][..self.width * self.height];
        let mut vals: Vec<f32> = Vec::with_capacity((2 * radius + 1).pow(2));
        for yy in yc.saturating_sub(radius)..=(yc + radius).min(self.height - 1) {
            let row = &plane[yy * self.width..][..self.width];
            for &v in &row[xc.saturating_sub(radius)..=(xc + radius).min(self.width - 1)] {
                if is_depth(v) {
                    vals.push(v);
                }
            }
        }
        let window = ((2 * radius + 1) * (2 * radius + 1)) as f64;
        if vals.is_empty() || (vals.len() as f64) < min_valid * window {
            return None;
        }
        Some(median(vals.into_iter().map(f64::from).collect()))
    }
}

/// Median of `v` (the mean of the two middle values for an even count); NaN
/// when empty.
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Settings of the depth prior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DepthOptions {
    /// Half-width of the median window, map px. Default 2 (5 × 5).
    pub window_radius: usize,
    /// Least fraction of the window's pixels that must be valid. Default 0.5.
    pub min_valid: f64,
    /// The first scale is the median of `D_n / t_n.z` over the sampled
    /// frames among the first this many (frame 1 always among them), and
    /// the prior refines it only with at least this many agreeing frames.
    /// Default 10:
    /// the track knows those frames' depths relative to frame 1 to about
    /// 0.1 %, far better than one map sample (a few %), so their median
    /// cuts the map's per-frame noise by about √10 without leaving frame 1.
    pub scale_frames: usize,
    /// A frame's prior is on only where the map's relative depth differs from
    /// the track's by at most this many expected standard deviations (the
    /// map's noise and the track's own depth uncertainty together). Default 3.
    pub gate_sigmas: f64,
    /// Floor on the map's estimated relative noise. Default 0.01: below it
    /// the estimate says more about the scene's smoothness than about the map.
    pub min_map_noise: f64,
    /// No prior at all when the map's estimated relative error is above
    /// this. Default 0.1: a map that scatters, or disagrees with the track,
    /// by more is either wrong or too noisy to help a track whose depth the
    /// cube's size gives to about 1 %.
    pub max_map_noise: f64,
    /// Factor on a chained track's predicted depth drift in the expected
    /// disagreement. Default 2: the measured drift is about twice what the
    /// windows' uncertainties predict (docs/long-videos.md).
    pub drift_factor: f64,
    /// Whether the per-frame prior is used at all (false: the map only sets
    /// the scale). Default true.
    pub prior: bool,
}

impl Default for DepthOptions {
    fn default() -> Self {
        DepthOptions {
            window_radius: 2,
            min_valid: 0.5,
            scale_frames: 10,
            gate_sigmas: 3.0,
            min_map_noise: 0.01,
            max_map_noise: 0.1,
            drift_factor: 2.0,
            prior: true,
        }
    }
}

impl DepthOptions {
    fn validate(&self) -> Result<(), SolveError> {
        let ok = (0.0..=1.0).contains(&self.min_valid)
            && self.scale_frames >= 1
            && self.gate_sigmas.is_finite()
            && self.gate_sigmas > 0.0
            && self.min_map_noise.is_finite()
            && self.min_map_noise > 0.0
            && self.max_map_noise >= self.min_map_noise
            && self.drift_factor.is_finite()
            && self.drift_factor >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(SolveError::InvalidInput(format!(
                "depth options out of range: {self:?}"
            )))
        }
    }
}

/// What the depth map did to a track: the `depth` block of a metric track
/// document ([`crate::TrackFile::depth`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepthInfo {
    /// Metres per scene unit of the unitless track: the map's depth of the
    /// tracked point over the track's, in frame 1 and the next few frames
    /// ([`DepthOptions::scale_frames`]) and, with the prior on, in every
    /// frame where the map agrees with the track ([`depth_prior`]).
    pub scale_m: f64,
    /// Frames with a valid depth at the tracked point.
    pub sampled: usize,
    /// Frames whose prior was on (the map agreeing with the track).
    pub used: usize,
    /// Frames of the track.
    pub frames: usize,
    /// The map's relative error at the tracked point as far as the track can
    /// tell: the larger of the frame-to-frame scatter of its disagreement
    /// with the track and that disagreement's typical size (floored at
    /// [`DepthOptions::min_map_noise`]).
    pub map_noise_rel: f64,
    /// Median over sampled frames of `|ln(d_n / t_n.z)|` before the prior:
    /// how far the map and the track disagree.
    pub median_disagreement_rel: f64,
    /// Why part of the map was not used, for the user; absent when all of it
    /// was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

/// The scale and the per-frame priors of one track.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthPrior {
    /// What [`DepthInfo`] reports.
    pub info: DepthInfo,
    /// The priors, for [`crate::refine::smooth_track_with_depth`]; empty when
    /// [`DepthOptions::prior`] is off or no frame agrees.
    pub terms: Vec<DepthTerm>,
}

/// The depth prior of a track with `poses` (unitless, frame 1's depth as
/// the generator set it) from `maps` of the video whose camera is `camera`.
///
/// `expected_rel[n]` is the track's own 1-σ relative depth error at frame `n`
/// (its uncertainty, plus drift for a chained track), `sigma_px` the pixel
/// noise (per coordinate) that the smoother's costs are in. The map's error
/// `σ_m` is estimated from `e_n = ln(d_n / z_n)`: the larger of its
/// frame-to-frame scatter (a track's depth is smooth, a map's per-frame
/// error is not) and its typical size `1.4826 median |e_n|` (which holds a
/// map's smooth bias too); a frame's
/// prior is on when `|e_n| ≤ gate · sqrt(σ_m² + expected_rel[n]²)`, with
/// weight `(σ_px / (σ_m d_n))²` and a Cauchy scale of that expected
/// disagreement: the map's variance decides how hard it pulls, the agreement
/// whether it pulls at all.
///
/// With the prior on and at least [`DepthOptions::scale_frames`] frames
/// agreeing, the scale moves by the agreeing frames' mean `e_n` (weighted
/// by `1 / τ_n²`), and the gate is drawn again at the new scale (twice):
/// the track knows its relative depths to about 0.1 %, so every agreeing
/// frame is a sample of the scale, and their mean averages the map's noise
/// and its slow bias over the whole track rather than its first frames.
/// A refined scale at which the map no longer agrees is dropped for the
/// first one.
///
/// Errors: a frame count other than the track's, or no valid depth at the
/// tracked point in frame 1 (nothing sets the scale).
pub fn depth_prior(
    poses: &[Pose],
    expected_rel: &[f64],
    camera: &Intrinsics,
    maps: &DepthMaps,
    sigma_px: f64,
    opts: &DepthOptions,
) -> Result<DepthPrior, SolveError> {
    opts.validate()?;
    camera.validate()?;
    let n = poses.len();
    if maps.frames() != n {
        return Err(SolveError::InvalidInput(format!(
            "the depth maps have {} frames, the track {n}",
            maps.frames()
        )));
    }
    let video = (camera.width, camera.height);
    let sample = |i: usize| -> Option<f64> {
        let t = poses[i].t;
        if t.z.is_nan() || t.z <= 0.0 {
            return None;
        }
        maps.sample(
            i,
            video,
            camera.project(&t),
            opts.window_radius,
            opts.min_valid,
        )
    };
    let z1 = poses.first().map(|p| p.t.z).unwrap_or(f64::NAN);
    if !(z1.is_finite() && z1 > 0.0) {
        return Err(SolveError::InvalidInput(
            "frame 1's pose is not in front of the camera".into(),
        ));
    }
    let raw: Vec<Option<f64>> = (0..n).map(sample).collect();
    if raw[0].is_none() {
        return Err(SolveError::InvalidInput(format!(
            "the depth map has no valid depth within {} map px of the tracked point in frame 1, \
             so it cannot set the metric scale",
            opts.window_radius
        )));
    }
    let first_scale = median(
        raw.iter()
            .zip(poses)
            .take(opts.scale_frames)
            .filter_map(|(d, p)| d.map(|d| d / p.t.z))
            .collect(),
    );
    let agreement = |scale: f64| Agreement::new(&raw, poses, expected_rel, scale, sigma_px, opts);
    let mut scale = first_scale;
    let mut a = agreement(scale);
    if opts.prior && a.consistent && a.terms.len() >= opts.scale_frames {
        // The scale as the one unknown the corners cannot see, with every
        // agreeing frame's map depth as its evidence: the map's per-frame
        // noise and slow bias average down over the whole track instead of
        // its first frames only. Once more with the frames that agree at
        // the refined scale.
        for _ in 0..2 {
            let Some(shift) = a.mean_log_disagreement() else {
                break;
            };
            scale *= math::exp(shift);
            a = agreement(scale);
            if !a.consistent || a.terms.len() < opts.scale_frames {
                // A refined scale at which the map no longer agrees is no
                // refinement: keep frame 1's.
                scale = first_scale;
                a = agreement(scale);
                break;
            }
        }
    }
    let Agreement {
        e,
        disagreement,
        noise,
        consistent,
        terms,
        ..
    } = a;
    let terms = if opts.prior && consistent {
        terms
    } else {
        Vec::new()
    };
    let mut warnings = Vec::new();
    if opts.prior && !consistent {
        warnings.push(format!(
            "the map's depth at the tracked point is off the track's by {:.1} % (scatter or \
             typical disagreement, more than {:.1} %): it only sets the scale",
            100.0 * noise,
            100.0 * opts.max_map_noise
        ));
    }
    let sampled = e.len();
    let used = terms.len();
    if sampled < n {
        warnings.push(format!(
            "no valid depth at the tracked point in {} of {n} frames: no prior there",
            n - sampled
        ));
    }
    if opts.prior && consistent && used < sampled {
        warnings.push(format!(
            "the map disagrees with the track in {} of {sampled} sampled frames \
             (median disagreement {:.1} %, map noise {:.1} %): no prior there",
            sampled - used,
            100.0 * disagreement,
            100.0 * noise
        ));
    }
    Ok(DepthPrior {
        info: DepthInfo {
            scale_m: scale,
            sampled,
            used,
            frames: n,
            map_noise_rel: noise,
            median_disagreement_rel: disagreement,
            warning: (!warnings.is_empty()).then(|| warnings.join("; ")),
        },
        terms,
    })
}

/// How a map agrees with a track at one scale: the per-frame log
/// disagreements `e_n = ln(D_n / (s t_n.z))`, the map's error as far as the
/// track can tell, and the priors of the frames within the gate.
struct Agreement {
    /// `(frame, e_n)` of the sampled frames.
    e: Vec<(usize, f64)>,
    /// Median `|e_n|`.
    disagreement: f64,
    /// The map's relative error `σ_m` ([`depth_prior`]).
    noise: f64,
    /// Whether `σ_m` is within [`DepthOptions::max_map_noise`].
    consistent: bool,
    /// The gated frames' priors (whether or not the map is consistent).
    terms: Vec<DepthTerm>,
    /// `(e_n, τ_n)` of the gated frames, as `terms`.
    gated: Vec<(f64, f64)>,
}

impl Agreement {
    fn new(
        raw: &[Option<f64>],
        poses: &[Pose],
        expected_rel: &[f64],
        scale: f64,
        sigma_px: f64,
        opts: &DepthOptions,
    ) -> Agreement {
        let e: Vec<(usize, f64)> = raw
            .iter()
            .enumerate()
            .filter_map(|(i, d)| d.map(|d| (i, math::ln(d / scale / poses[i].t.z))))
            .collect();
        let diffs: Vec<f64> = e.windows(2).map(|w| (w[1].1 - w[0].1).abs()).collect();
        let disagreement = median(e.iter().map(|(_, v)| v.abs()).collect());
        // MAD-to-σ for a normal (1.4826); a difference has twice the
        // variance of one value. The scatter misses a map's smooth bias,
        // which the typical disagreement includes: the larger of the two is
        // the map's error as far as the track can tell.
        let scatter = if diffs.is_empty() {
            0.0
        } else {
            1.4826 * median(diffs) / std::f64::consts::SQRT_2
        };
        let noise = scatter.max(1.4826 * disagreement).max(opts.min_map_noise);
        let mut terms = Vec::new();
        let mut gated = Vec::new();
        for &(i, ei) in &e {
            let tau = gate_scale(noise, expected_rel, i);
            if ei.abs() > opts.gate_sigmas * tau {
                continue;
            }
            let target = raw[i].expect("sampled") / scale;
            terms.push(DepthTerm {
                frame: i,
                target,
                weight: (sigma_px / (noise * target)).powi(2),
                loss_scale: tau * target,
            });
            gated.push((ei, tau));
        }
        Agreement {
            e,
            disagreement,
            noise,
            consistent: noise <= opts.max_map_noise,
            terms,
            gated,
        }
    }

    /// The gated frames' mean `e_n`, each weighted by `1 / τ_n²` (the
    /// expected disagreement): the log of the factor by which the scale
    /// should change for them to agree on average. `None` without frames.
    fn mean_log_disagreement(&self) -> Option<f64> {
        let (mut sw, mut swe) = (0.0, 0.0);
        for &(e, tau) in &self.gated {
            let w = 1.0 / (tau * tau);
            sw += w;
            swe += w * e;
        }
        (sw > 0.0).then(|| swe / sw)
    }
}

/// `τ_n = sqrt(σ_m² + σ_z,n²)`: the expected disagreement of frame `n`, from
/// the map's error and the track's own (0 where that is unknown).
fn gate_scale(noise: f64, expected_rel: &[f64], i: usize) -> f64 {
    let own = expected_rel.get(i).copied().unwrap_or(0.0);
    let own = if own.is_finite() { own } else { 0.0 };
    (noise * noise + own * own).sqrt()
}

/// `sd / z`, 0 where that is not a number (an unknown uncertainty): a
/// frame without one adds nothing to the expected disagreement.
pub(crate) fn relative_std(sd: f64, z: f64) -> f64 {
    let v = sd / z;
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// The pixel noise (per coordinate) behind a track's smoothing costs: the
/// median corner RMS of its detected frames after the first over √2 (RMS is
/// per point, two coordinates), no lower than 0.1 px; 0.5 px when no frame
/// after the first was detected.
pub fn pixel_sigma(track: &TrackResult) -> f64 {
    let rms: Vec<f64> = track
        .frames
        .iter()
        .skip(1)
        .filter(|f| f.status == FrameStatus::Detected && f.rms_px.is_finite())
        .map(|f| f.rms_px)
        .collect();
    if rms.is_empty() {
        0.5
    } else {
        (median(rms) / std::f64::consts::SQRT_2).max(0.1)
    }
}

/// Per frame, a track's 1-σ relative depth uncertainty (`trans_std / t.z`,
/// 0 where unknown).
pub fn relative_depth_std(track: &TrackResult) -> Vec<f64> {
    track
        .frames
        .iter()
        .map(|f| relative_std(f.trans_std, f.pose.t.z))
        .collect()
}

impl TrackResult {
    /// Applies a depth map to a finished track: the prior from its current
    /// (smoothed) poses ([`depth_prior`], the map of the video whose camera
    /// is `camera`), then smoothing again with it ([`Self::resmooth_with_depth`];
    /// not when `tracker.smooth` is off, then the map only sets the scale).
    /// The track stays unitless; [`DepthInfo::scale_m`] turns it into metres
    /// ([`crate::TrackFile::to_metric`]).
    pub fn apply_depth(
        &mut self,
        camera: &Intrinsics,
        maps: &DepthMaps,
        tracker: &TrackerOptions,
        opts: &DepthOptions,
    ) -> Result<DepthInfo, SolveError> {
        let opts = DepthOptions {
            prior: opts.prior && tracker.smooth.is_some(),
            ..*opts
        };
        let prior = depth_prior(
            &self.poses(),
            &relative_depth_std(self),
            camera,
            maps,
            pixel_sigma(self),
            &opts,
        )?;
        if !prior.terms.is_empty() {
            self.resmooth_with_depth(tracker, &prior.terms)?;
        }
        Ok(prior.info)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn maps_of(
        frames: usize,
        h: usize,
        w: usize,
        f: impl Fn(usize, usize, usize) -> f32,
    ) -> DepthMaps {
        let mut data = Vec::with_capacity(frames * h * w);
        for n in 0..frames {
            for y in 0..h {
                for x in 0..w {
                    data.push(f(n, y, x));
                }
            }
        }
        DepthMaps::new(frames, h, w, data).unwrap()
    }

    #[test]
    fn sample_is_a_window_median_at_the_rescaled_pixel() {
        // Depth = column index + 1 at 64x32 for a 128x64 video: video pixel
        // (40, 20) is map pixel (20, 10).
        let m = maps_of(1, 32, 64, |_, _, x| x as f32 + 1.0);
        let d = m
            .sample(0, (128, 64), Vector2::new(40.0, 20.0), 2, 0.5)
            .unwrap();
        assert_eq!(d, 21.0);
        // Holes and one wild value: the median ignores both.
        let m = maps_of(1, 32, 64, |_, y, x| match (x, y) {
            (20, 10) => 1000.0,
            (19, _) | (21, 9) => f32::NAN,
            (22, 11) => -1.0,
            _ => 3.0,
        });
        assert_eq!(
            m.sample(0, (128, 64), Vector2::new(40.0, 20.0), 2, 0.5),
            Some(3.0)
        );
        // Too few valid pixels, off the map, another frame.
        let m = maps_of(1, 32, 64, |_, _, x| if x == 20 { 2.0 } else { f32::NAN });
        assert_eq!(
            m.sample(0, (128, 64), Vector2::new(40.0, 20.0), 2, 0.5),
            None
        );
        assert_eq!(
            m.sample(0, (128, 64), Vector2::new(40.0, 20.0), 0, 0.5),
            Some(2.0)
        );
        assert_eq!(
            m.sample(0, (128, 64), Vector2::new(-3.0, 20.0), 2, 0.5),
            None
        );
        assert_eq!(
            m.sample(1, (128, 64), Vector2::new(40.0, 20.0), 0, 0.5),
            None
        );
    }

    #[test]
    fn bad_maps_are_errors() {
        assert!(DepthMaps::new(0, 4, 4, Vec::new()).is_err());
        assert!(DepthMaps::new(1, 4, 4, vec![1.0; 15]).is_err());
        let e = DepthMaps::new(2, 2, 2, vec![f32::NAN; 8])
            .unwrap_err()
            .to_string();
        assert!(e.contains("no valid depth"), "{e}");
    }

    fn line_track(n: usize, z: impl Fn(usize) -> f64) -> Vec<Pose> {
        (0..n)
            .map(|i| Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, z(i))))
            .collect()
    }

    #[test]
    fn prior_scales_gates_and_weights() {
        let k = Intrinsics::from_fov_deg(64, 64, 45.0).unwrap();
        let n = 20;
        let truth = |i: usize| 1.0 + 0.02 * i as f64;
        // The track is right up to scale; the map is at 2.5 m per unit, with
        // its last quarter 20 % too deep: no prior there.
        let poses = line_track(n, truth);
        let map = |from: usize| {
            maps_of(n, 16, 16, move |i, _, _| {
                let wrong = if i >= from { 1.2 } else { 1.0 };
                (2.5 * truth(i) * wrong * (1.0 + 0.01 * ((i * 7 % 5) as f64 - 2.0))) as f32
            })
        };
        let rel = vec![0.005; n];
        let p = depth_prior(&poses, &rel, &k, &map(15), 0.3, &DepthOptions::default()).unwrap();
        // The agreeing frames' mean log ratio, of noise ±2 % in full cycles.
        assert!((p.info.scale_m - 2.5).abs() < 1e-3, "{:?}", p.info);
        // Without the prior, the median of the first 10 frames' ratios.
        let scale_only = DepthOptions {
            prior: false,
            ..DepthOptions::default()
        };
        let q = depth_prior(&poses, &rel, &k, &map(15), 0.3, &scale_only).unwrap();
        assert!((q.info.scale_m - 2.5).abs() < 1e-6, "{:?}", q.info);
        assert_eq!((p.info.sampled, p.info.frames), (n, n));
        assert!(p.terms.iter().all(|t| t.frame < 15), "{:?}", p.terms);
        assert_eq!(p.info.used, 15);
        assert!(p.info.warning.as_deref().unwrap().contains("disagrees"));
        for t in &p.terms {
            let want = (0.3 / (p.info.map_noise_rel * t.target)).powi(2);
            assert!((t.weight - want).abs() < 1e-9 * want);
        }
        // Half of it wrong: the typical disagreement is that of a bad map,
        // which then only sets the scale.
        let p = depth_prior(&poses, &rel, &k, &map(10), 0.3, &DepthOptions::default()).unwrap();
        assert!(
            p.terms.is_empty() && p.info.map_noise_rel > 0.1,
            "{:?}",
            p.info
        );
        assert!(p
            .info
            .warning
            .as_deref()
            .unwrap()
            .contains("only sets the scale"));
        // Another frame count; no depth in frame 1.
        let short = maps_of(n - 1, 16, 16, |_, _, _| 1.0);
        assert!(depth_prior(&poses, &rel, &k, &short, 0.3, &DepthOptions::default()).is_err());
        let hole = maps_of(n, 16, 16, |i, _, _| if i == 0 { f32::NAN } else { 1.0 });
        let e = depth_prior(&poses, &rel, &k, &hole, 0.3, &DepthOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame 1"), "{e}");
        // Frames without depth: no prior there, and a warning.
        let part = maps_of(n, 16, 16, |i, _, _| {
            if i % 4 == 3 {
                f32::NAN
            } else {
                (2.0 * truth(i)) as f32
            }
        });
        let p = depth_prior(&poses, &rel, &k, &part, 0.3, &DepthOptions::default()).unwrap();
        assert_eq!(p.info.sampled, n - n / 4);
        assert_eq!(p.info.used, p.info.sampled);
        assert!(p.info.warning.as_deref().unwrap().contains("5 of 20"));
        let off = DepthOptions {
            prior: false,
            ..DepthOptions::default()
        };
        let p = depth_prior(&poses, &rel, &k, &part, 0.3, &off).unwrap();
        assert!(p.terms.is_empty() && (p.info.scale_m - 2.0).abs() < 1e-6);
    }

    #[test]
    fn every_agreeing_frame_refines_the_scale() {
        // 5 % independent noise per frame: the first 10 frames' median is
        // off by about 2 %, the mean over 200 frames by about 0.4 %.
        let k = Intrinsics::from_fov_deg(64, 64, 45.0).unwrap();
        let n = 200;
        let truth = |i: usize| 1.0 + 0.3 * math::sin(i as f64 / 30.0);
        let poses = line_track(n, truth);
        let mut rng = crate::synth::Rng::new(19);
        let noise: Vec<f64> = (0..n).map(|_| 0.05 * rng.normal()).collect();
        let maps = maps_of(n, 8, 8, |i, _, _| {
            (1.5 * truth(i) * (1.0 + noise[i])) as f32
        });
        let rel = vec![0.002; n];
        let err = |prior: bool| {
            let opts = DepthOptions {
                prior,
                max_map_noise: 0.2,
                ..DepthOptions::default()
            };
            let p = depth_prior(&poses, &rel, &k, &maps, 0.3, &opts).unwrap();
            (p.info.scale_m / 1.5 - 1.0).abs()
        };
        let (first, all) = (err(false), err(true));
        assert!(
            all < 0.01 && all < 0.5 * first,
            "first 10 {first}, all {all}"
        );
    }
}
