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

/// A quad's corners in [`front_winding`] order, with its [`Quad::clipped`]
/// flags in the same order.
pub fn front_winding_quad(q: &Quad) -> ([Vector2<f64>; 4], [bool; 4]) {
    let c = &q.clipped;
    if signed_area(&q.corners) <= 0.0 {
        (q.corners, *c)
    } else {
        (
            [q.corners[0], q.corners[3], q.corners[2], q.corners[1]],
            [c[0], c[3], c[2], c[1]],
        )
    }
}

/// A border-cut quad ([`Quad::is_clipped`]) is assigned only to the face its
/// colour names, and only where each of its own corners lies within this
/// multiple of its size (square root of its visible area) of the face's
/// projected vertex, and each vertex the border hid is projected outside the
/// image or within that distance of its border: with half its corners
/// missing, a looser rule would let the cut outline pass for another face.
pub const CLIPPED_MAX_DISTANCE: f64 = 0.5;

/// [`quad_face_distance`] for a border-cut quad (`clipped` flags in the
/// quad's order): the largest distance over its own corners, `None` for a
/// shift under which a hidden vertex would be projected farther than `limit`
/// px inside the `width × height` image.
fn clipped_face_distance(
    quad: &[Vector2<f64>; 4],
    clipped: &[bool; 4],
    proj: &[Vector2<f64>; 4],
    limit: f64,
    width: f64,
    height: f64,
) -> (f64, usize) {
    let depth = |p: &Vector2<f64>| p.x.min(p.y).min(width - 1.0 - p.x).min(height - 1.0 - p.y);
    let mut best = (f64::INFINITY, 0);
    for shift in 0..4 {
        let mut d = 0.0f64;
        for k in 0..4 {
            let p = &proj[(k + shift) % 4];
            if clipped[k] {
                if depth(p) > limit {
                    d = f64::INFINITY;
                }
            } else {
                d = d.max((quad[k] - p).norm());
            }
        }
        if d < best.0 {
            best = (d, shift);
        }
    }
    best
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
        let (qc, clipped) = front_winding_quad(q);
        let size = q.area.max(1.0).sqrt();
        for f in Face::ALL {
            let Some(p) = proj[f.index()] else { continue };
            let believed = color_to_face[q.color.index()];
            let (d, s) = if q.is_clipped() {
                if believed.unwrap_or(q.color) != f || !is_front_facing(cube, pose, f) {
                    continue;
                }
                let limit = CLIPPED_MAX_DISTANCE * size;
                let (d, s) = clipped_face_distance(
                    &qc,
                    &clipped,
                    &p,
                    limit,
                    f64::from(k.width),
                    f64::from(k.height),
                );
                if d > limit {
                    continue;
                }
                (d, s)
            } else {
                quad_face_distance(&qc, &p)
            };
            if d > opts.max_distance * size {
                continue;
            }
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
                    clipped: [false; 4],
                }
            })
            .collect()
    }

    /// A border-cut quad is the face its colour names only where the vertex
    /// it lacks is projected off the image (or near its border).
    #[test]
    fn a_cut_quad_matches_only_where_its_hidden_vertex_is_off_the_image() {
        let (k, cube, p) = setup();
        let f = Face::PosX;
        let v0 = project_faces(&cube, &p, &k)[f.index()].unwrap()[0];
        // The same view, the image cut 10 px to the right of vertex 0.
        let cut = Intrinsics {
            cx: k.cx - v0.x - 10.0,
            ..k
        };
        let quad = |kk: &Intrinsics, color: Face| {
            let c = project_faces(&cube, &p, kk)[f.index()].unwrap();
            Quad {
                color,
                corners: c,
                area: 0.8 * signed_area(&c).abs(),
                pixels: 0,
                refined: true,
                edge_rms: 0.1,
                lines: None,
                clipped: [true, false, false, false],
            }
        };
        let run = |q: Quad, kk: &Intrinsics| {
            match_quads(
                &[q],
                &cube,
                &p,
                kk,
                &identity_colors(),
                &MatchOptions::default(),
            )
        };
        let m = run(quad(&cut, f), &cut);
        assert_eq!(m.len(), 1);
        assert_eq!((m[0].face, m[0].shift), (f, 0));
        assert!(m[0].distance < 1e-9);
        // Its hidden vertex would be in plain view: not this face.
        assert!(run(quad(&k, f), &k).is_empty());
        // Another colour's cut quad is not taken for this face.
        assert!(run(quad(&cut, Face::PosY), &cut).is_empty());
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
