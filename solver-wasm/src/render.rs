//! The proxy renderer: the cube's visible faces in flat colours on black.
//!
//! Geometry follows docs/conventions.md (Camera, Pose, Rendering): OpenCV
//! camera, `X_cam = R X_cube + t`, pixel `(i, j)`
//! is the unit square `[i − 0.5, i + 0.5] × [j − 0.5, j + 0.5]`. The cube is
//! convex, so after back-face culling the visible faces never overlap and a
//! pixel's colour is simply `Σ coverage_f · colour_f` (black contributes nothing).
//! Each face is clipped against a near plane in camera space before projection,
//! so any finite pose renders without panicking.

use nalgebra::{Vector2, Vector3};

use crate::camera::Intrinsics;
use crate::cube::{Cube, Face};
use crate::error::SolveError;
use crate::image::RgbImage;
use crate::math;
use crate::pose::Pose;

/// How pixels on face boundaries are anti-aliased.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AntiAlias {
    /// Analytic coverage: the exact area of the pixel square inside the face.
    Exact,
    /// `k × k` point samples per pixel at the sub-pixel centres
    /// `(i − 0.5 + (a + 0.5) / k, j − 0.5 + (b + 0.5) / k)`, averaged.
    /// `k = 2` is what the released renderer does (draw at 2×, area-average
    /// down). `k` is clamped to `1..=MAX_SUPERSAMPLE`.
    Supersample(u32),
}

/// Largest supersampling factor honoured by [`AntiAlias::Supersample`].
pub const MAX_SUPERSAMPLE: u32 = 64;

/// Near plane, as a fraction of the cube edge: geometry closer to the camera
/// than this (camera z, scene units) is clipped away.
pub const NEAR_PLANE_EDGES: f64 = 1e-3;

/// Most vertices a polygon may have in [`polygon_coverage`].
pub const MAX_POLYGON_VERTICES: usize = 16;

/// A convex polygon in pixel coordinates with a fixed capacity, so that the
/// per-frame path never allocates.
#[derive(Clone, Copy)]
struct Poly {
    n: usize,
    p: [Vector2<f64>; MAX_POLYGON_VERTICES],
}

impl Poly {
    fn new() -> Self {
        Poly {
            n: 0,
            p: [Vector2::zeros(); MAX_POLYGON_VERTICES],
        }
    }

    fn from_slice(pts: &[Vector2<f64>]) -> Self {
        let mut poly = Poly::new();
        poly.n = pts.len();
        poly.p[..pts.len()].copy_from_slice(pts);
        poly
    }

    fn pts(&self) -> &[Vector2<f64>] {
        &self.p[..self.n]
    }

    /// Twice the signed area (positive when counter-clockwise in x-right/y-down
    /// coordinates taken as a plain x-y plane).
    fn area2(&self) -> f64 {
        let pts = self.pts();
        let mut s = 0.0;
        for i in 0..pts.len() {
            let a = pts[i];
            let b = pts[(i + 1) % pts.len()];
            s += a.x * b.y - b.x * a.y;
        }
        s
    }

    fn bounds(&self) -> (Vector2<f64>, Vector2<f64>) {
        let mut lo = Vector2::repeat(f64::INFINITY);
        let mut hi = Vector2::repeat(f64::NEG_INFINITY);
        for q in self.pts() {
            lo = lo.inf(q);
            hi = hi.sup(q);
        }
        (lo, hi)
    }
}

/// Inclusive pixel rectangle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct PixelRect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

/// The pixels whose squares may overlap `[lo, hi]`, clamped to the image;
/// `None` when none do.
fn pixel_rect(
    lo: Vector2<f64>,
    hi: Vector2<f64>,
    width: usize,
    height: usize,
) -> Option<PixelRect> {
    if width == 0 || height == 0 {
        return None;
    }
    let (w, h) = (width as f64, height as f64);
    // Pixel i covers [i - 0.5, i + 0.5], so the pixel holding x is floor(x + 0.5).
    if !(hi.x > -0.5 && hi.y > -0.5 && lo.x < w - 0.5 && lo.y < h - 0.5) {
        return None;
    }
    let clamp = |v: f64, n: f64| (v + 0.5).floor().clamp(0.0, n - 1.0) as usize;
    Some(PixelRect {
        x0: clamp(lo.x, w),
        y0: clamp(lo.y, h),
        x1: clamp(hi.x, w),
        y1: clamp(hi.y, h),
    })
}

/// One polygon edge as a normalised line: `d(p) = nx·x + ny·y + c` is the signed
/// distance in px, positive inside. `h` is the largest `|d|` change across a
/// pixel square (half its extent along the normal).
#[derive(Clone, Copy, Default)]
struct EdgeLine {
    nx: f64,
    ny: f64,
    c: f64,
    h: f64,
}

/// Receives a polygon's pixel coverage. Fully covered runs come as spans so
/// that the renderer can fill them without per-pixel arithmetic.
trait CoverageSink {
    /// Pixels `x0..=x1` of row `y` are fully covered.
    fn full_span(&mut self, y: usize, x0: usize, x1: usize);
    /// Pixel `(x, y)` is covered by the fraction `cov` in `(0, 1]`.
    fn partial(&mut self, x: usize, y: usize, cov: f64);
}

/// Adapts a closure to [`CoverageSink`], spans expanded to single pixels.
struct FnSink<F: FnMut(usize, usize, f64)>(F);

impl<F: FnMut(usize, usize, f64)> CoverageSink for FnSink<F> {
    fn full_span(&mut self, y: usize, x0: usize, x1: usize) {
        for x in x0..=x1 {
            (self.0)(x, y, 1.0);
        }
    }
    fn partial(&mut self, x: usize, y: usize, cov: f64) {
        (self.0)(x, y, cov);
    }
}

/// Pixel coverage by a convex polygon, with the scratch space the supersampler needs.
#[derive(Default, Clone)]
struct Rasterizer {
    counts: Vec<u32>,
}

impl Rasterizer {
    /// Reports the pixels of the polygon with coverage > 0 to `sink`, row by row.
    /// `poly` must be convex with finite coordinates and at least 3 vertices.
    #[inline]
    fn rasterize(
        &mut self,
        poly: &Poly,
        width: usize,
        height: usize,
        aa: AntiAlias,
        sink: &mut impl CoverageSink,
    ) {
        let (lo, hi) = poly.bounds();
        let Some(rect) = pixel_rect(lo, hi, width, height) else {
            return;
        };
        match aa {
            AntiAlias::Exact => rasterize_exact(poly, rect, sink),
            AntiAlias::Supersample(k) => {
                let k = k.clamp(1, MAX_SUPERSAMPLE) as usize;
                if self.counts.len() < width {
                    self.counts.resize(width, 0);
                }
                rasterize_supersampled(poly, rect, width, k, &mut self.counts, sink);
            }
        }
    }
}

/// Exact area coverage. Pixels whose square lies on the inner side of every edge
/// by at least its half-extent are full; pixels beyond any edge by that much are
/// empty; only the rest (within ~1 px of the boundary) are clipped exactly.
fn rasterize_exact(poly: &Poly, rect: PixelRect, sink: &mut impl CoverageSink) {
    let area2 = poly.area2();
    if area2 == 0.0 || !area2.is_finite() {
        return;
    }
    let orient = area2.signum();
    let mut edges = [EdgeLine::default(); MAX_POLYGON_VERTICES];
    let mut ne = 0;
    let pts = poly.pts();
    for i in 0..pts.len() {
        let a = pts[i];
        let b = pts[(i + 1) % pts.len()];
        let dx = b.x - a.x;
        let dy = b.y - a.y;
        let len = math::hypot(dx, dy);
        if len == 0.0 {
            continue;
        }
        // Interior is to the left of a->b for positive orientation: cross(b - a, p - a) > 0.
        let nx = -dy * orient / len;
        let ny = dx * orient / len;
        edges[ne] = EdgeLine {
            nx,
            ny,
            c: -(nx * a.x + ny * a.y),
            h: 0.5 * (nx.abs() + ny.abs()),
        };
        ne += 1;
    }
    let edges = &edges[..ne];
    let (x0, x1) = (rect.x0 as f64, rect.x1 as f64);

    for j in rect.y0..=rect.y1 {
        let y = j as f64;
        // Per-row x intervals (as reals) where pixels are "not fully outside"
        // (cand) and "fully inside" (full) every edge.
        let (mut cand_lo, mut cand_hi) = (x0, x1);
        let (mut full_lo, mut full_hi) = (x0, x1);
        let mut full_possible = true;
        let mut row_empty = false;
        for e in edges {
            let b = e.ny * y + e.c;
            if e.nx > 0.0 {
                cand_lo = cand_lo.max((-e.h - b) / e.nx);
                full_lo = full_lo.max((e.h - b) / e.nx);
            } else if e.nx < 0.0 {
                cand_hi = cand_hi.min((-e.h - b) / e.nx);
                full_hi = full_hi.min((e.h - b) / e.nx);
            } else {
                if b <= -e.h {
                    row_empty = true;
                    break;
                }
                if b < e.h {
                    full_possible = false;
                }
            }
        }
        if row_empty || cand_lo > cand_hi {
            continue;
        }
        // Both bounds already lie within [x0, x1], so the casts are in range.
        let cx0 = cand_lo.ceil() as usize;
        let cx1 = cand_hi.floor() as usize;
        if cx0 > cx1 {
            continue;
        }
        let (fx0, fx1) = if full_possible && full_lo <= full_hi {
            let a = (full_lo.ceil() as usize).max(cx0);
            let b = (full_hi.floor() as usize).min(cx1);
            if a <= b {
                (a, b)
            } else {
                (cx1 + 1, cx1)
            }
        } else {
            (cx1 + 1, cx1)
        };
        let partial_end = fx0.min(cx1 + 1);
        for i in cx0..partial_end {
            let a = pixel_clip_area(edges, i as f64, y);
            if a > 0.0 {
                sink.partial(i, j, a);
            }
        }
        if fx0 <= fx1 {
            sink.full_span(j, fx0, fx1);
            for i in fx1 + 1..=cx1 {
                let a = pixel_clip_area(edges, i as f64, y);
                if a > 0.0 {
                    sink.partial(i, j, a);
                }
            }
        }
    }
}

/// Area of the unit square on the inner side of one edge, from the signed
/// distance `d` of the square's centre (|d| < h). Closed form: with `a >= b`
/// the absolute normal components and `u = d + h` the distance from the
/// outermost corner, the covered part is a triangle, then a trapezoid band,
/// then the square less a triangle.
#[inline]
fn half_plane_area(e: &EdgeLine, d: f64) -> f64 {
    let (a, b) = {
        let (p, q) = (e.nx.abs(), e.ny.abs());
        if p >= q {
            (p, q)
        } else {
            (q, p)
        }
    };
    let u = d + e.h;
    let area = if u <= b {
        u * u / (2.0 * a * b)
    } else if u <= a {
        (u - 0.5 * b) / a
    } else {
        let v = a + b - u;
        1.0 - v * v / (2.0 * a * b)
    };
    area.clamp(0.0, 1.0)
}

/// Area of the pixel square centred at `(x, y)` inside all `edges`: closed form
/// when one edge cuts it (most boundary pixels), otherwise by clipping the
/// square (Sutherland–Hodgman) against each cutting edge.
fn pixel_clip_area(edges: &[EdgeLine], x: f64, y: f64) -> f64 {
    let mut cut = [(0usize, 0.0f64); MAX_POLYGON_VERTICES];
    let mut nc = 0;
    for (i, e) in edges.iter().enumerate() {
        let d = e.nx * x + e.ny * y + e.c;
        if d >= e.h {
            continue;
        }
        if d <= -e.h {
            return 0.0;
        }
        cut[nc] = (i, d);
        nc += 1;
    }
    match nc {
        0 => return 1.0,
        1 => return half_plane_area(&edges[cut[0].0], cut[0].1),
        _ => {}
    }
    // Local coordinates around the pixel centre keep the numbers small and exact.
    const N: usize = 4 + MAX_POLYGON_VERTICES;
    let mut buf_a = [[0.0f64; 2]; N];
    let mut buf_b = [[0.0f64; 2]; N];
    buf_a[..4].copy_from_slice(&[[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]);
    let mut n = 4;
    let (mut cur, mut nxt) = (&mut buf_a, &mut buf_b);
    for &(ei, d) in &cut[..nc] {
        let e = &edges[ei];
        let f = |q: &[f64; 2]| d + e.nx * q[0] + e.ny * q[1];
        let mut m = 0;
        for i in 0..n {
            let p = cur[i];
            let q = cur[(i + 1) % n];
            let (fp, fq) = (f(&p), f(&q));
            if fp >= 0.0 {
                nxt[m] = p;
                m += 1;
            }
            if (fp >= 0.0) != (fq >= 0.0) {
                let t = fp / (fp - fq);
                nxt[m] = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
                m += 1;
            }
        }
        n = m;
        std::mem::swap(&mut cur, &mut nxt);
        if n < 3 {
            return 0.0;
        }
    }
    let mut s = 0.0;
    for i in 0..n {
        let p = cur[i];
        let q = cur[(i + 1) % n];
        s += p[0] * q[1] - q[0] * p[1];
    }
    // The square starts counter-clockwise and clipping keeps the orientation.
    (0.5 * s).clamp(0.0, 1.0)
}

/// Point-sampled coverage, scanline by scanline. Each sample row crosses the
/// convex polygon in one interval; an edge counts for sample rows `y` with
/// `y_lo <= y < y_hi`, a sample for `x_left <= x < x_right`. Crossings are
/// computed from the edge's endpoints in a fixed (y-sorted) order, so two faces
/// that share an edge get bit-identical crossings and a sample on the shared
/// edge is counted exactly once.
fn rasterize_supersampled(
    poly: &Poly,
    rect: PixelRect,
    width: usize,
    k: usize,
    counts: &mut [u32],
    sink: &mut impl CoverageSink,
) {
    let kf = k as f64;
    let inv_k2 = 1.0 / (kf * kf);
    let total = (width * k) as f64;
    let pts = poly.pts();
    for j in rect.y0..=rect.y1 {
        let mut touched_lo = usize::MAX;
        let mut touched_hi = 0usize;
        for s in 0..k {
            let ys = ((j * k + s) as f64 + 0.5) / kf - 0.5;
            let mut xl = f64::INFINITY;
            let mut xr = f64::NEG_INFINITY;
            let mut crossings = 0;
            for i in 0..pts.len() {
                let a = pts[i];
                let b = pts[(i + 1) % pts.len()];
                if a.y == b.y {
                    continue;
                }
                let (lo, hi) = if a.y < b.y { (a, b) } else { (b, a) };
                if !(lo.y <= ys && ys < hi.y) {
                    continue;
                }
                let x = lo.x + (ys - lo.y) * (hi.x - lo.x) / (hi.y - lo.y);
                xl = xl.min(x);
                xr = xr.max(x);
                crossings += 1;
            }
            if crossings < 2 {
                continue;
            }
            // Sample m sits at x = (m + 0.5) / k - 0.5; first sample at or right of x.
            let first = |x: f64| ((x + 0.5) * kf - 0.5).ceil().clamp(0.0, total) as usize;
            // Rounding may put a crossing a hair outside the polygon's bounds;
            // keep samples within the face's pixel rectangle regardless.
            let (lo, hi) = (rect.x0 * k, (rect.x1 + 1) * k);
            let (ms, me) = (first(xl).clamp(lo, hi), first(xr).clamp(lo, hi));
            if ms >= me {
                continue;
            }
            let (ps, pe) = (ms / k, (me - 1) / k);
            if ps == pe {
                counts[ps] += (me - ms) as u32;
            } else {
                counts[ps] += ((ps + 1) * k - ms) as u32;
                for c in &mut counts[ps + 1..pe] {
                    *c += k as u32;
                }
                counts[pe] += (me - pe * k) as u32;
            }
            touched_lo = touched_lo.min(ps);
            touched_hi = touched_hi.max(pe);
        }
        if touched_lo > touched_hi {
            continue;
        }
        let full = (k * k) as u32;
        let mut run: Option<usize> = None;
        for (i, c) in counts[touched_lo..=touched_hi].iter_mut().enumerate() {
            let x = touched_lo + i;
            if *c == full {
                run.get_or_insert(x);
            } else {
                if let Some(r0) = run.take() {
                    sink.full_span(j, r0, x - 1);
                }
                if *c > 0 {
                    sink.partial(x, j, f64::from(*c) * inv_k2);
                }
            }
            *c = 0;
        }
        if let Some(r0) = run {
            sink.full_span(j, r0, touched_hi);
        }
    }
}

/// Calls `emit(x, y, coverage)` for every pixel of a `width × height` image that
/// the convex `polygon` (pixel coordinates, either winding) covers, with the
/// coverage in `(0, 1]` as a fraction of the pixel's area (exact area, or the
/// fraction of sample points, depending on `aa`). Pixels are visited row by row.
///
/// This is the float path under [`Renderer`]: it lets tests and tools check
/// coverage before rounding to 8 bits. It allocates a scratch row per call in
/// supersampling mode; the renderer keeps one.
///
/// Errors when the polygon has fewer than 3 or more than
/// [`MAX_POLYGON_VERTICES`] vertices or a non-finite coordinate. Convexity is
/// not checked; a non-convex polygon gives meaningless coverage.
pub fn polygon_coverage(
    polygon: &[Vector2<f64>],
    width: u32,
    height: u32,
    aa: AntiAlias,
    mut emit: impl FnMut(u32, u32, f64),
) -> Result<(), SolveError> {
    if polygon.len() < 3 || polygon.len() > MAX_POLYGON_VERTICES {
        return Err(SolveError::InvalidInput(format!(
            "a polygon needs 3 to {MAX_POLYGON_VERTICES} vertices, got {}",
            polygon.len()
        )));
    }
    if polygon
        .iter()
        .any(|p| !(p.x.is_finite() && p.y.is_finite()))
    {
        return Err(SolveError::InvalidInput(
            "polygon has a non-finite vertex".into(),
        ));
    }
    let poly = Poly::from_slice(polygon);
    let mut sink = FnSink(|x: usize, y: usize, c: f64| emit(x as u32, y as u32, c));
    Rasterizer::default().rasterize(&poly, width as usize, height as usize, aa, &mut sink);
    Ok(())
}

/// Camera-space data of a posed cube, with the near plane that clips it.
struct PosedCube {
    cam: [Vector3<f64>; 8],
    near: f64,
}

impl PosedCube {
    /// `None` when the cube or pose cannot be rendered (non-finite numbers,
    /// edge not positive).
    fn new(cube: &Cube, pose: &Pose) -> Option<Self> {
        if !(cube.edge.is_finite() && cube.edge > 0.0) {
            return None;
        }
        let cam = cube.vertices().map(|v| pose.apply(&v));
        if cam.iter().any(|v| v.iter().any(|x| !x.is_finite())) {
            return None;
        }
        Some(PosedCube {
            cam,
            near: (NEAR_PLANE_EDGES * cube.edge).max(f64::MIN_POSITIVE),
        })
    }

    /// Whether the face's outer side faces the camera centre. Faces seen
    /// edge-on are culled too (they cover no area).
    fn front_facing(&self, face: Face) -> bool {
        let v = face.vertices();
        let (a, b, c) = (self.cam[v[0]], self.cam[v[1]], self.cam[v[2]]);
        // The vertex order winds about the outward normal, so this is the normal.
        let n = (b - a).cross(&(c - b));
        n.dot(&a) < 0.0
    }

    /// The face clipped to `z >= near` and projected; `None` when nothing remains.
    fn clipped_projection(&self, face: Face, k: &Intrinsics) -> Option<Poly> {
        let v = face.vertices().map(|i| self.cam[i]);
        let mut out = Poly::new();
        for i in 0..4 {
            let p = v[i];
            let q = v[(i + 1) % 4];
            let p_in = p.z >= self.near;
            if p_in {
                out.p[out.n] = k.project(&p);
                out.n += 1;
            }
            if p_in != (q.z >= self.near) {
                // Interpolate from a fixed endpoint so that the neighbouring face,
                // which walks this edge the other way, gets the same point.
                let (s, e) = if p_in { (q, p) } else { (p, q) };
                let t = (self.near - s.z) / (e.z - s.z);
                let mut x = s + (e - s) * t;
                x.z = self.near;
                out.p[out.n] = k.project(&x);
                out.n += 1;
            }
        }
        if out.n < 3
            || out
                .pts()
                .iter()
                .any(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return None;
        }
        Some(out)
    }
}

/// Projected corners of each visible face, in [`Face::ALL`] order, corners in
/// the face's own vertex order ([`Face::vertices`]), pixel coordinates.
///
/// "Visible" means front-facing with all four corners in front of the near
/// plane (camera z ≥ [`NEAR_PLANE_EDGES`] · edge); faces that cross the near
/// plane are left out because their corners have no image. Corners may lie
/// outside the image.
pub fn visible_faces(cube: &Cube, pose: &Pose, k: &Intrinsics) -> Vec<(Face, [Vector2<f64>; 4])> {
    let Some(pc) = PosedCube::new(cube, pose) else {
        return Vec::new();
    };
    Face::ALL
        .iter()
        .filter(|&&f| pc.front_facing(f))
        .filter_map(|&f| {
            let v = f.vertices();
            if v.iter().any(|&i| pc.cam[i].z < pc.near) {
                return None;
            }
            Some((f, v.map(|i| k.project(&pc.cam[i]))))
        })
        .collect()
}

/// A reusable renderer of proxy frames. It keeps its scratch buffers between
/// calls, so rendering a sequence allocates only when the frame size grows.
#[derive(Default, Clone)]
pub struct Renderer {
    raster: Rasterizer,
    /// Float RGB of partly covered pixels, one entry per image pixel, all zero
    /// between calls (only the entries in `touched` are ever non-zero).
    acc: Vec<[f32; 3]>,
    /// Indices of the pixels with non-zero `acc`.
    touched: Vec<usize>,
}

/// Writes fully covered pixels straight into the frame and collects partly
/// covered ones in float, where contributions of neighbouring faces add up
/// before a single rounding.
struct FrameSink<'a> {
    data: &'a mut [u8],
    acc: &'a mut [[f32; 3]],
    touched: &'a mut Vec<usize>,
    width: usize,
    color: [u8; 3],
    colorf: [f32; 3],
}

impl CoverageSink for FrameSink<'_> {
    #[inline]
    fn full_span(&mut self, y: usize, x0: usize, x1: usize) {
        let row = &mut self.data[(y * self.width + x0) * 3..(y * self.width + x1 + 1) * 3];
        for px in row.chunks_exact_mut(3) {
            px.copy_from_slice(&self.color);
        }
    }

    #[inline]
    fn partial(&mut self, x: usize, y: usize, cov: f64) {
        let idx = y * self.width + x;
        let a = &mut self.acc[idx];
        if *a == [0.0; 3] {
            self.touched.push(idx);
        }
        let c = cov as f32;
        a[0] += c * self.colorf[0];
        a[1] += c * self.colorf[1];
        a[2] += c * self.colorf[2];
    }
}

impl Renderer {
    /// A renderer with empty scratch buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Renders `cube` at `pose` under `k` into `out`, which is resized to
    /// `k.width × k.height` and overwritten. Flat face colours ([`Face::color`])
    /// on black, weighted by coverage and rounded to the nearest level.
    ///
    /// Never panics: a non-finite pose or a non-positive edge gives a black
    /// frame, and so does a camera inside the cube (all faces are culled).
    pub fn render_into(
        &mut self,
        cube: &Cube,
        pose: &Pose,
        k: &Intrinsics,
        aa: AntiAlias,
        out: &mut RgbImage,
    ) {
        let (w, h) = (k.width as usize, k.height as usize);
        out.width = k.width;
        out.height = k.height;
        out.data.clear();
        out.data.resize(w * h * 3, 0);

        let Some(pc) = PosedCube::new(cube, pose) else {
            return;
        };
        if self.acc.len() != w * h {
            // `touched` indexes the old size; a fresh zeroed buffer replaces both.
            self.acc.clear();
            self.acc.resize(w * h, [0.0; 3]);
            self.touched.clear();
        }
        for face in Face::ALL {
            if !pc.front_facing(face) {
                continue;
            }
            let Some(poly) = pc.clipped_projection(face, k) else {
                continue;
            };
            let color = face.color();
            let mut sink = FrameSink {
                data: &mut out.data,
                acc: &mut self.acc,
                touched: &mut self.touched,
                width: w,
                color,
                colorf: color.map(f32::from),
            };
            self.raster.rasterize(&poly, w, h, aa, &mut sink);
        }
        for &idx in &self.touched {
            let a = std::mem::replace(&mut self.acc[idx], [0.0; 3]);
            let d = &mut out.data[idx * 3..idx * 3 + 3];
            // A pixel filled by one face may also get a vanishing sliver from its
            // neighbour, so add what is already there. `as` saturates at 255.
            for c in 0..3 {
                d[c] = (a[c] + f32::from(d[c]) + 0.5) as u8;
            }
        }
        self.touched.clear();
    }

    /// Like [`Renderer::render_into`], returning a new frame.
    pub fn render(&mut self, cube: &Cube, pose: &Pose, k: &Intrinsics, aa: AntiAlias) -> RgbImage {
        let mut out = RgbImage::new(0, 0);
        self.render_into(cube, pose, k, aa, &mut out);
        out
    }
}

/// One-off render with a fresh [`Renderer`] (see [`Renderer::render_into`]).
pub fn render(cube: &Cube, pose: &Pose, k: &Intrinsics, aa: AntiAlias) -> RgbImage {
    Renderer::new().render(cube, pose, k, aa)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;
    use crate::pose::so3_exp;

    fn setup(q: (f64, f64)) -> (Intrinsics, Cube, Pose) {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        let cube = Cube::for_image(512, k.fy);
        let pose = canonical_pose(&k, Vector2::new(q.0, q.1));
        (k, cube, pose)
    }

    fn shoelace(p: &[Vector2<f64>]) -> f64 {
        0.5 * Poly::from_slice(p).area2().abs()
    }

    /// Per-pixel total coverage of all visible faces, as f64.
    fn total_coverage(cube: &Cube, pose: &Pose, k: &Intrinsics, aa: AntiAlias) -> Vec<f64> {
        let (w, h) = (k.width as usize, k.height as usize);
        let mut cov = vec![0.0; w * h];
        let pc = PosedCube::new(cube, pose).unwrap();
        for face in Face::ALL {
            if !pc.front_facing(face) {
                continue;
            }
            if let Some(poly) = pc.clipped_projection(face, k) {
                polygon_coverage(poly.pts(), k.width, k.height, aa, |x, y, c| {
                    cov[y as usize * w + x as usize] += c
                })
                .unwrap();
            }
        }
        cov
    }

    fn inside_convex(poly: &[Vector2<f64>], p: Vector2<f64>) -> bool {
        let s = Poly::from_slice(poly).area2().signum();
        (0..poly.len()).all(|i| {
            let a = poly[i];
            let b = poly[(i + 1) % poly.len()];
            s * ((b - a).perp(&(p - a))) >= 0.0
        })
    }

    #[test]
    fn exact_coverage_sums_to_polygon_area() {
        for q in [(300.0, 200.0), (256.0, 256.0), (101.3, 407.9)] {
            let (k, cube, pose) = setup(q);
            let faces = visible_faces(&cube, &pose, &k);
            assert_eq!(faces.len(), 3);
            for (face, corners) in &faces {
                let mut sum = 0.0;
                let mut max_cov: f64 = 0.0;
                polygon_coverage(corners, k.width, k.height, AntiAlias::Exact, |_, _, c| {
                    sum += c;
                    max_cov = max_cov.max(c);
                })
                .unwrap();
                let area = shoelace(corners);
                assert!(area > 100.0);
                assert!((sum - area).abs() < 1e-6, "{face:?}: {sum} vs {area}");
                assert!(max_cov <= 1.0);
            }
        }
        // A skinny triangle and a sub-pixel triangle, both inside the image.
        for tri in [
            [
                Vector2::new(10.2, 10.7),
                Vector2::new(200.9, 13.1),
                Vector2::new(11.0, 12.0),
            ],
            [
                Vector2::new(5.1, 5.2),
                Vector2::new(5.4, 5.25),
                Vector2::new(5.2, 5.45),
            ],
        ] {
            let mut sum = 0.0;
            polygon_coverage(&tri, 256, 64, AntiAlias::Exact, |_, _, c| sum += c).unwrap();
            assert!(
                (sum - shoelace(&tri)).abs() < 1e-9,
                "{sum} vs {}",
                shoelace(&tri)
            );
        }
    }

    #[test]
    fn closed_form_matches_clipping() {
        for i in 0..2000 {
            let ang = i as f64 * 0.0137;
            let (nx, ny) = (math::cos(ang), math::sin(ang));
            let h = 0.5 * (nx.abs() + ny.abs());
            let d = ((i * 7919) % 1000) as f64 / 1000.0 * 2.0 * h - h;
            let e = EdgeLine { nx, ny, c: d, h };
            // Two copies of the same edge force the clipping path.
            let clipped = pixel_clip_area(&[e, e], 0.0, 0.0);
            let closed = pixel_clip_area(&[e], 0.0, 0.0);
            assert!(
                (clipped - closed).abs() < 1e-12,
                "{ang} {d}: {clipped} vs {closed}"
            );
        }
    }

    #[test]
    fn exact_coverage_of_axis_aligned_square() {
        // [1.25, 3.75] x [2.5, 4.5]: known per-pixel areas.
        let sq = [
            Vector2::new(1.25, 2.5),
            Vector2::new(3.75, 2.5),
            Vector2::new(3.75, 4.5),
            Vector2::new(1.25, 4.5),
        ];
        let mut cov = [[0.0; 8]; 8];
        polygon_coverage(&sq, 8, 8, AntiAlias::Exact, |x, y, c| {
            cov[y as usize][x as usize] = c
        })
        .unwrap();
        let col = [0.0, 0.25, 1.0, 1.0, 0.25, 0.0];
        let row = [0.0, 0.0, 0.0, 1.0, 1.0, 0.0];
        for y in 0..6 {
            for x in 0..6 {
                assert!(
                    (cov[y][x] - col[x] * row[y]).abs() < 1e-12,
                    "({x},{y}) {}",
                    cov[y][x]
                );
            }
        }
    }

    #[test]
    fn shared_edges_have_no_seams() {
        for q in [(300.0, 200.0), (256.0, 256.0), (101.3, 407.9)] {
            let (k, cube, pose) = setup(q);
            let faces = visible_faces(&cube, &pose, &k);
            let w = k.width as usize;
            for aa in [
                AntiAlias::Exact,
                AntiAlias::Supersample(2),
                AntiAlias::Supersample(5),
            ] {
                let cov = total_coverage(&cube, &pose, &k, aa);
                let mut checked = 0;
                for (idx, &c) in cov.iter().enumerate() {
                    if c == 0.0 {
                        continue;
                    }
                    let (x, y) = ((idx % w) as f64, (idx / w) as f64);
                    // The silhouette is convex, so a square whose corners are all
                    // in some face lies wholly inside it.
                    let inside = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
                        .iter()
                        .all(|&(dx, dy)| {
                            let p = Vector2::new(x + dx, y + dy);
                            faces.iter().any(|(_, f)| inside_convex(f, p))
                        });
                    if inside {
                        assert!((c - 1.0).abs() < 1e-9, "{aa:?} {q:?} ({x},{y}): {c}");
                        checked += 1;
                    } else {
                        assert!(c <= 1.0 + 1e-9);
                    }
                }
                assert!(checked > 5000, "{checked}");
            }
        }
    }

    #[test]
    fn supersampling_approaches_exact() {
        let (k, cube, pose) = setup((300.0, 200.0));
        let exact = total_coverage(&cube, &pose, &k, AntiAlias::Exact);
        let mut prev_mean = f64::INFINITY;
        for s in [2, 8, 32] {
            let ss = total_coverage(&cube, &pose, &k, AntiAlias::Supersample(s));
            let diffs: Vec<f64> = exact.iter().zip(&ss).map(|(a, b)| (a - b).abs()).collect();
            let boundary = exact.iter().filter(|&&c| c > 0.0 && c < 1.0).count() as f64;
            let mean = diffs.iter().sum::<f64>() / boundary;
            let max = diffs.iter().cloned().fold(0.0, f64::max);
            // Each sample row errs by at most one sample per edge crossing.
            assert!(max <= 2.0 / s as f64 + 1e-9, "k={s}: max {max}");
            assert!(mean < prev_mean, "k={s}: mean {mean} vs {prev_mean}");
            prev_mean = mean;
            let sum_e: f64 = exact.iter().sum();
            let sum_s: f64 = ss.iter().sum();
            assert!((sum_e - sum_s).abs() / sum_e < 0.5 / s as f64, "k={s}");
        }
        assert!(prev_mean < 0.01, "{prev_mean}");
        let a = render(&cube, &pose, &k, AntiAlias::Exact);
        let b = render(&cube, &pose, &k, AntiAlias::Supersample(8));
        let mad: f64 = a
            .data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| (*x as f64 - *y as f64).abs())
            .sum::<f64>()
            / a.data.len() as f64;
        assert!(mad < 0.1, "{mad}");
    }

    #[test]
    fn render_rounds_the_float_coverage() {
        for q in [(300.0, 200.0), (256.0, 256.0), (101.3, 407.9)] {
            let (k, cube, pose) = setup(q);
            let w = k.width as usize;
            for aa in [
                AntiAlias::Exact,
                AntiAlias::Supersample(2),
                AntiAlias::Supersample(3),
            ] {
                let mut want = vec![0.0f64; w * k.height as usize * 3];
                for (face, c) in visible_faces(&cube, &pose, &k) {
                    let col = face.color();
                    polygon_coverage(&c, k.width, k.height, aa, |x, y, cov| {
                        let i = (y as usize * w + x as usize) * 3;
                        for ch in 0..3 {
                            want[i + ch] += cov * f64::from(col[ch]);
                        }
                    })
                    .unwrap();
                }
                let img = render(&cube, &pose, &k, aa);
                for (i, (&got, &v)) in img.data.iter().zip(&want).enumerate() {
                    let expect = (v + 0.5).floor().min(255.0);
                    // The renderer sums in f32; allow a flip only right at a rounding tie.
                    let near_tie = (v.fract() - 0.5).abs() < 1e-3;
                    assert!(
                        f64::from(got) == expect || near_tie,
                        "{aa:?} {q:?} byte {i}: {got} vs {v}"
                    );
                }
            }
        }
    }

    #[test]
    fn canonical_render_shows_the_three_face_colours() {
        let (k, cube, pose) = setup((300.0, 200.0));
        for aa in [AntiAlias::Exact, AntiAlias::Supersample(2)] {
            let img = render(&cube, &pose, &k, aa);
            assert_eq!((img.width, img.height), (512, 512));
            for (face, c) in visible_faces(&cube, &pose, &k) {
                let centroid = c.iter().sum::<Vector2<f64>>() / 4.0;
                let (x, y) = (centroid.x.round() as usize, centroid.y.round() as usize);
                assert_eq!(img.as_frame().rgb(x, y), face.color(), "{face:?}");
            }
            assert_eq!(img.as_frame().rgb(0, 0), [0, 0, 0]);
            assert!(img.as_frame().rgb(300, 200).iter().all(|&v| v > 0));
        }
    }

    #[test]
    fn nothing_visible_gives_black() {
        let (k, cube, pose) = setup((256.0, 256.0));
        let black = RgbImage::new(512, 512);
        let cases = [
            // Behind the camera.
            Pose::new(pose.r, Vector3::new(0.0, 0.0, -1.0)),
            // Far off to the side, in front.
            Pose::new(pose.r, Vector3::new(50.0, 0.0, 1.0)),
            // Camera inside the cube.
            Pose::new(pose.r, Vector3::new(0.0, 0.0, 0.01)),
            // Non-finite.
            Pose::new(pose.r, Vector3::new(f64::NAN, 0.0, 1.0)),
            Pose::new(pose.r, Vector3::new(0.0, f64::INFINITY, 1.0)),
        ];
        let mut r = Renderer::new();
        for p in cases {
            for aa in [AntiAlias::Exact, AntiAlias::Supersample(2)] {
                assert_eq!(r.render(&cube, &p, &k, aa), black, "{p:?}");
            }
        }
        for bad in [Cube::new(0.0), Cube::new(-1.0), Cube::new(f64::NAN)] {
            assert_eq!(r.render(&bad, &pose, &k, AntiAlias::Exact), black);
        }
    }

    #[test]
    fn extreme_poses_do_not_panic() {
        // A small frame: many of these poses fill it, and debug builds are slow.
        let k = Intrinsics::from_fov_deg(128, 96, 45.0).unwrap();
        let cube = Cube::for_image(96, k.fy);
        let mut r = Renderer::new();
        let mut img = RgbImage::new(1, 1);
        let (mut lit, mut lit_straddling) = (0, 0);
        // A deterministic sweep of rotations and translations through and
        // around the camera, including ones where the cube straddles z = 0.
        for i in 0..400 {
            let f = i as f64;
            let w = Vector3::new(
                math::sin(f * 0.37),
                math::cos(f * 0.61),
                math::sin(f * 0.13),
            ) * 3.0;
            let t = Vector3::new(
                math::sin(f * 0.71) * 1.6,
                math::cos(f * 0.29) * 1.6,
                math::sin(f * 0.17) * 1.2 + 0.16,
            ) * cube.edge;
            let p = Pose::new(so3_exp(&w), t);
            let z = cube.vertices().map(|v| p.apply(&v).z);
            let straddles = z.iter().any(|&z| z < 0.0) && z.iter().any(|&z| z > 0.0);
            for aa in [AntiAlias::Exact, AntiAlias::Supersample(3)] {
                r.render_into(&cube, &p, &k, aa, &mut img);
                let any = img.data.iter().any(|&v| v > 0);
                lit += usize::from(any);
                lit_straddling += usize::from(any && straddles);
            }
        }
        assert!(lit > 50, "{lit}");
        assert!(lit_straddling > 10, "{lit_straddling}");
        // A huge cube in front of the camera fills the whole frame with one face.
        let big = Cube::new(100.0);
        let p = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 0.0, 50.5));
        for aa in [AntiAlias::Exact, AntiAlias::Supersample(2)] {
            let img = r.render(&big, &p, &k, aa);
            assert!(img.data.chunks(3).all(|c| c == Face::NegZ.color()));
        }
        // A face crossing the near plane still draws its front part.
        let p = Pose::new(
            nalgebra::Matrix3::identity(),
            Vector3::new(0.0, cube.edge * 0.55, cube.edge * 0.4),
        );
        let img = r.render(&cube, &p, &k, AntiAlias::Exact);
        assert!(img.data.chunks(3).any(|c| c == Face::NegY.color()));
        assert!(visible_faces(&cube, &p, &k).is_empty());
        // Zero-sized images are fine too.
        let k0 = Intrinsics {
            width: 0,
            height: 0,
            ..k
        };
        let p = canonical_pose(&k, Vector2::new(64.0, 48.0));
        assert!(r.render(&cube, &p, &k0, AntiAlias::Exact).data.is_empty());
        assert!(r
            .render(&cube, &p, &k0, AntiAlias::Supersample(0))
            .data
            .is_empty());
    }

    #[test]
    fn deterministic_and_reusable() {
        let (k, cube, pose) = setup((300.0, 200.0));
        let mut r = Renderer::new();
        let small = Intrinsics::from_fov_deg(64, 48, 45.0).unwrap();
        for aa in [AntiAlias::Exact, AntiAlias::Supersample(2)] {
            let a = r.render(&cube, &pose, &k, aa);
            // A differently sized frame in between must not leak into the next.
            let _ = r.render(&Cube::new(0.5), &pose, &small, aa);
            let mut b = RgbImage::new(3, 3);
            b.data.fill(77);
            r.render_into(&cube, &pose, &k, aa, &mut b);
            assert_eq!(a, b);
            assert_eq!(a, render(&cube, &pose, &k, aa));
        }
    }

    #[test]
    fn polygon_coverage_rejects_bad_input() {
        let p = Vector2::new(1.0, 1.0);
        assert!(polygon_coverage(&[p, p], 8, 8, AntiAlias::Exact, |_, _, _| {}).is_err());
        let nan = Vector2::new(f64::NAN, 0.0);
        assert!(polygon_coverage(&[p, nan, p], 8, 8, AntiAlias::Exact, |_, _, _| {}).is_err());
        let many = [p; MAX_POLYGON_VERTICES + 1];
        assert!(polygon_coverage(&many, 8, 8, AntiAlias::Exact, |_, _, _| {}).is_err());
    }

    #[test]
    fn visible_faces_match_culling_and_order() {
        let (k, cube, pose) = setup((300.0, 200.0));
        let faces = visible_faces(&cube, &pose, &k);
        let names: Vec<Face> = faces.iter().map(|f| f.0).collect();
        assert_eq!(names, vec![Face::NegZ, Face::PosX, Face::PosY]);
        // The shared vertex (+x, +y, −z) lands on the query pixel in every face.
        let shared = 0b011;
        for (face, c) in &faces {
            let i = face.vertices().iter().position(|&v| v == shared).unwrap();
            assert!((c[i] - Vector2::new(300.0, 200.0)).norm() < 1e-9);
        }
    }
}
