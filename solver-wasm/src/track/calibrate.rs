//! Frame-1 calibration of the proxy renderer: its pixel registration and
//! silhouette dilation, measured on frame 1, whose pose is known when the
//! query pixel is given.

use nalgebra::{Matrix3, Vector3};

use super::{registered, InitSource, Tracker};
use crate::camera::Intrinsics;
use crate::canonical::canonical_pose;
use crate::cube::Cube;
use crate::detect::{Detector, Quad};
use crate::matching::project_faces;
use crate::pose::Pose;

impl Tracker {
    /// Measures the proxy renderer's pixel registration and silhouette dilation
    /// on frame 1, whose pose is known when the query is given, and sets the
    /// camera and detector to correct them. Returns whether anything changed.
    pub(super) fn calibrate(&mut self, quads: &[Quad]) -> bool {
        if !self.options.auto_register || self.init != InitSource::Query {
            return false;
        }
        let Some(q) = self.query else { return false };
        let pose = canonical_pose(&self.intrinsics, q);
        let Some(c) = calibrate_first_frame(quads, &self.cube, &pose, &self.intrinsics) else {
            return false;
        };
        self.registration = [c.0, c.1];
        self.solver.intrinsics = registered(&self.intrinsics, self.registration);
        let mut opts = self.options.solve.detect;
        opts.silhouette_shift_px = c.2;
        // Measured on frame 1's faces; faces that shrink with distance get a
        // proportionally smaller correction (see DetectOptions).
        let areas: Vec<f64> = quads
            .iter()
            .filter(|q| q.refined && q.area > 800.0)
            .map(|q| q.area)
            .collect();
        opts.silhouette_ref_area = areas.iter().sum::<f64>() / areas.len().max(1) as f64;
        opts.silhouette_background_luma = silhouette_background(quads);
        self.silhouette_shift = c.2;
        match Detector::new(opts) {
            Ok(d) => {
                self.detector = d;
                true
            }
            Err(_) => false,
        }
    }
}

/// Median luma of the background beyond the silhouette edges of `quads`
/// (0, black, when none has one).
fn silhouette_background(quads: &[Quad]) -> f64 {
    let mut l: Vec<f64> = quads
        .iter()
        .filter(|q| q.refined)
        .filter_map(|q| q.lines)
        .flatten()
        .filter(|l| l.silhouette && l.background_luma.is_finite())
        .map(|l| l.background_luma)
        .collect();
    if l.is_empty() {
        return 0.0;
    }
    l.sort_by(|a, b| a.total_cmp(b));
    l[l.len() / 2]
}

/// Fits the proxy renderer's registration `(dx, dy)` (px: where the design
/// projection lands in the video) and silhouette dilation `δ` (px, outline
/// edges pushed outwards) to frame 1's fitted edge lines under its known pose:
/// each line's offset from its true edge is `n·(dx, dy) + δ·[silhouette]`.
/// `None` unless enough lines of both kinds agree to a fraction of a pixel.
/// `quads` must come from a detector with no silhouette shift.
pub fn calibrate_first_frame(
    quads: &[Quad],
    cube: &Cube,
    pose: &Pose,
    k: &Intrinsics,
) -> Option<(f64, f64, f64)> {
    let proj = project_faces(cube, pose, k);
    let mut rows: Vec<([f64; 3], f64)> = Vec::new();
    for q in quads.iter().filter(|q| q.refined && q.area > 800.0) {
        let (Some(lines), Some(p)) = (q.lines, proj[q.color.index()]) else {
            continue;
        };
        for (i, l) in lines.iter().enumerate() {
            if l.samples < 8 {
                continue;
            }
            let mid = (q.corners[i] + q.corners[(i + 1) % 4]) / 2.0;
            // The true edge of this face nearest to the detected one.
            let (dist, m) = (0..4)
                .map(|j| {
                    let m = (p[j] + p[(j + 1) % 4]) / 2.0;
                    ((m - mid).norm(), m)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))?;
            if dist > 4.0 {
                continue;
            }
            let sil = if l.silhouette { 1.0 } else { 0.0 };
            rows.push(([l.normal.x, l.normal.y, sil], l.offset - l.normal.dot(&m)));
        }
    }
    let n_sil = rows.iter().filter(|r| r.0[2] > 0.5).count();
    if rows.len() < 8 || n_sil < 3 || rows.len() - n_sil < 2 {
        return None;
    }
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for (a, b) in &rows {
        let a = Vector3::from(*a);
        ata += a * a.transpose();
        atb += a * *b;
    }
    let x = ata.try_inverse()? * atb;
    let rms = (rows
        .iter()
        .map(|(a, b)| (Vector3::from(*a).dot(&x) - b).powi(2))
        .sum::<f64>()
        / rows.len() as f64)
        .sqrt();
    let ok = x.iter().all(|v| v.is_finite()) && x.xy().norm() < 2.0 && x.z.abs() < 1.0 && rms < 0.4;
    ok.then_some((x.x, x.y, x.z))
}
