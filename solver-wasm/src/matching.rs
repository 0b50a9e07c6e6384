//! Assignment of detected quadrilaterals to cube faces (paper Supp. A.2):
//! smallest largest-corner distance over the four cyclic orders under a pose
//! estimate, combined with colour so that neither a colour drift nor a large
//! motion flips a face.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::cube::{Cube, Face};
use crate::detect::polygon::signed_area;
use crate::detect::Quad;
use crate::pose::Pose;

/// One quad assigned to one face.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaceMatch {
    /// Index into the detected quads.
    pub quad: usize,
    /// The cube face it shows.
    pub face: Face,
    /// Corner `k` of the quad (in [`front_winding`] order) is vertex
    /// `face.vertices()[(k + shift) % 4]`.
    pub shift: usize,
    /// Largest corner distance to the projected face under the pose used, px.
    pub distance: f64,
}

/// Settings of the matcher.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MatchOptions {
    /// Extra cost, as a multiple of the quad's size (square root of its area),
    /// of assigning a quad to a face other than the one its colour names.
    pub color_penalty: f64,
    /// Quads farther than this multiple of their size from every face are left
    /// unassigned.
    pub max_distance: f64,
}

impl Default for MatchOptions {
    fn default() -> Self {
        MatchOptions {
            color_penalty: 1.0,
            max_distance: 2.5,
        }
    }
}

/// Projected corners of every face under `pose`, in each face's vertex order;
/// `None` for faces with a vertex at or behind the camera.
pub fn project_faces(cube: &Cube, pose: &Pose, k: &Intrinsics) -> [Option<[Vector2<f64>; 4]>; 6] {
    let verts = cube.vertices().map(|v| pose.apply(&v));
    Face::ALL.map(|f| {
        let idx = f.vertices();
        if idx.iter().any(|&i| verts[i].z <= 1e-6) {
            return None;
        }
        Some(idx.map(|i| k.project(&verts[i])))
    })
}

/// Whether `face` faces the camera under `pose`.
pub fn is_front_facing(cube: &Cube, pose: &Pose, face: Face) -> bool {
    let c = pose.apply(&cube.face_center(face));
    (pose.r * face.normal()).dot(&c) < 0.0
}

/// Quad corners in the winding of a front-facing face's vertex order:
/// counter-clockwise on screen (negative [`signed_area`] with y down).
pub fn front_winding(q: &[Vector2<f64>; 4]) -> [Vector2<f64>; 4] {
    if signed_area(q) <= 0.0 {
        *q
    } else {
        [q[0], q[3], q[2], q[1]]
    }
}

/// Smallest over cyclic shifts of the largest corner distance between `quad`
/// (in [`front_winding`] order) and `proj` (a face in vertex order): `(distance, shift)`.
pub fn quad_face_distance(quad: &[Vector2<f64>; 4], proj: &[Vector2<f64>; 4]) -> (f64, usize) {
    let mut best = (f64::INFINITY, 0);
    for shift in 0..4 {
        let d = (0..4)
            .map(|k| (quad[k] - proj[(k + shift) % 4]).norm())
            .fold(0.0, f64::max);
        if d < best.0 {
            best = (d, shift);
        }
    }
    best
}

/// Assigns quads to distinct faces under `pose`, minimising the total of the
/// geometric distances plus the colour penalties. `color_to_face[c]` is the face
/// that colour `c` (a [`Face`] index into the detector's colours) is believed to
/// show; `None` for no belief.
pub fn match_quads(
    quads: &[Quad],
    cube: &Cube,
    pose: &Pose,
    k: &Intrinsics,
    color_to_face: &[Option<Face>; 6],
    opts: &MatchOptions,
) -> Vec<FaceMatch> {
    let proj = project_faces(cube, pose, k);
    let n = quads.len().min(6);
    // cost[j][i], shift[j][i]
    let mut cost = [[f64::INFINITY; 6]; 6];
    let mut shifts = [[0usize; 6]; 6];
    let mut dist = [[f64::INFINITY; 6]; 6];
    for (j, q) in quads.iter().take(n).enumerate() {
        let qc = front_winding(&q.corners);
        let size = q.area.max(1.0).sqrt();
        for f in Face::ALL {
            let Some(p) = proj[f.index()] else { continue };
            let (d, s) = quad_face_distance(&qc, &p);
            if d > opts.max_distance * size {
                continue;
            }
            let believed = color_to_face[q.color.index()];
            let penalty = match believed {
                Some(b) if b != f => opts.color_penalty * size,
                _ => 0.0,
            };
            cost[j][f.index()] = d + penalty;
            shifts[j][f.index()] = s;
            dist[j][f.index()] = d;
        }
    }
    // Exhaustive search over injective assignments (at most 6 quads, usually
    // 1–3): each quad takes a face or stays unassigned at a cost that makes
    // any admissible face preferable.
    let mut search = Assignment {
        cost: &cost,
        n,
        cur: [None; 6],
        best: [None; 6],
        best_total: f64::INFINITY,
    };
    search.run(0, 0, 0.0);
    let best = search.best;
    (0..n)
        .filter_map(|j| {
            best[j].map(|i| FaceMatch {
                quad: j,
                face: Face::ALL[i],
                shift: shifts[j][i],
                distance: dist[j][i],
            })
        })
        .collect()
}

/// Branch-and-bound over injective quad-to-face assignments.
struct Assignment<'a> {
    cost: &'a [[f64; 6]; 6],
    n: usize,
    cur: [Option<usize>; 6],
    best: [Option<usize>; 6],
    best_total: f64,
}

impl Assignment<'_> {
    /// Cost of leaving a quad unassigned: above any admissible face.
    const UNASSIGNED: f64 = 1e6;

    fn run(&mut self, j: usize, used: u8, total: f64) {
        if total >= self.best_total {
            return;
        }
        if j == self.n {
            self.best_total = total;
            self.best = self.cur;
            return;
        }
        for i in 0..6 {
            if used & (1 << i) == 0 && self.cost[j][i].is_finite() {
                self.cur[j] = Some(i);
                self.run(j + 1, used | (1 << i), total + self.cost[j][i]);
            }
        }
        self.cur[j] = None;
        self.run(j + 1, used, total + Self::UNASSIGNED);
    }
}

/// The colour belief of the palette of docs/conventions.md, Cube: each colour
/// shows its own face.
pub fn identity_colors() -> [Option<Face>; 6] {
    Face::ALL.map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;

    fn setup() -> (Intrinsics, Cube, Pose) {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        let cube = Cube::for_image(512, k.fy);
        let p = canonical_pose(&k, Vector2::new(300.0, 200.0));
        (k, cube, p)
    }

    fn quads_from(
        cube: &Cube,
        pose: &Pose,
        k: &Intrinsics,
        color: impl Fn(Face) -> Face,
    ) -> Vec<Quad> {
        let proj = project_faces(cube, pose, k);
        Face::ALL
            .iter()
            .filter(|f| is_front_facing(cube, pose, **f))
            .map(|&f| {
                let p = proj[f.index()].unwrap();
                // Start the quad at another corner to exercise the shift.
                let c = [p[2], p[3], p[0], p[1]];
                Quad {
                    color: color(f),
                    corners: c,
                    area: signed_area(&c).abs(),
                    pixels: 0,
                    refined: true,
                    edge_rms: 0.1,
                    lines: None,
                }
            })
            .collect()
    }

    #[test]
    fn front_faces_project_clockwise() {
        let (k, cube, p) = setup();
        let proj = project_faces(&cube, &p, &k);
        for f in Face::ALL {
            let a = signed_area(&proj[f.index()].unwrap());
            assert_eq!(a < 0.0, is_front_facing(&cube, &p, f), "{f:?}");
        }
    }

    #[test]
    fn exact_quads_match_their_faces() {
        let (k, cube, p) = setup();
        let quads = quads_from(&cube, &p, &k, |f| f);
        assert_eq!(quads.len(), 3);
        let m = match_quads(
            &quads,
            &cube,
            &p,
            &k,
            &identity_colors(),
            &MatchOptions::default(),
        );
        assert_eq!(m.len(), 3);
        for fm in m {
            assert_eq!(fm.face, quads[fm.quad].color);
            assert_eq!(fm.shift, 2);
            assert!(fm.distance < 1e-9);
        }
    }

    #[test]
    fn geometry_overrides_a_wrong_colour_and_colour_resolves_large_motion() {
        let (k, cube, p) = setup();
        // Colour drift: the white face reads as yellow; geometry is exact.
        let quads = quads_from(
            &cube,
            &p,
            &k,
            |f| if f == Face::NegZ { Face::PosZ } else { f },
        );
        let m = match_quads(
            &quads,
            &cube,
            &p,
            &k,
            &identity_colors(),
            &MatchOptions {
                color_penalty: 0.3,
                ..Default::default()
            },
        );
        assert!(m.iter().all(|fm| fm.distance < 1e-9));
        // Large motion: the prior is rotated 40 degrees about the view axis;
        // colour keeps each quad on its face.
        let turned = Pose::new(crate::pose::so3_exp(&(p.t.normalize() * 0.7)) * p.r, p.t);
        let quads = quads_from(&cube, &p, &k, |f| f);
        let m = match_quads(
            &quads,
            &cube,
            &turned,
            &k,
            &identity_colors(),
            &MatchOptions::default(),
        );
        for fm in m {
            assert_eq!(fm.face, quads[fm.quad].color);
        }
    }
}
