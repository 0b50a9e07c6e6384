//! The proxy cube: vertices, faces, face colours and the default edge length.
//!
//! Vertex `i` has coordinates `((i & 1) ? +1 : -1, (i & 2) ? +1 : -1, (i & 4) ? +1 : -1) * edge / 2`
//! in the cube frame. Each face lists its four vertices counter-clockwise about its
//! outward normal (right-handed), so a face seen from outside has a fixed winding.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// One of the six faces, named by its outward normal in the cube frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Face {
    /// −z, white.
    NegZ,
    /// +z, yellow.
    PosZ,
    /// −x, cyan.
    NegX,
    /// +x, green.
    PosX,
    /// −y, blue.
    NegY,
    /// +y, red.
    PosY,
}

impl Face {
    /// All faces in index order (the order of [`Face::index`]).
    pub const ALL: [Face; 6] = [
        Face::NegZ,
        Face::PosZ,
        Face::NegX,
        Face::PosX,
        Face::NegY,
        Face::PosY,
    ];

    /// Index 0..6 in [`Face::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Face from its index in [`Face::ALL`]; `None` when `i >= 6`.
    pub fn from_index(i: usize) -> Option<Face> {
        Face::ALL.get(i).copied()
    }

    /// Axis of the outward normal (0 = x, 1 = y, 2 = z) and its sign (+1 or −1).
    pub fn axis_sign(self) -> (usize, f64) {
        match self {
            Face::NegZ => (2, -1.0),
            Face::PosZ => (2, 1.0),
            Face::NegX => (0, -1.0),
            Face::PosX => (0, 1.0),
            Face::NegY => (1, -1.0),
            Face::PosY => (1, 1.0),
        }
    }

    /// Unit outward normal in the cube frame.
    pub fn normal(self) -> Vector3<f64> {
        let (a, s) = self.axis_sign();
        let mut n = Vector3::zeros();
        n[a] = s;
        n
    }

    /// Flat colour of the face, RGB (docs/conventions.md, Cube; the paper lists
    /// them BGR).
    pub fn color(self) -> [u8; 3] {
        match self {
            Face::NegZ => [255, 255, 255],
            Face::PosZ => [255, 255, 0],
            Face::NegX => [0, 230, 230],
            Face::PosX => [75, 240, 0],
            Face::NegY => [30, 30, 255],
            Face::PosY => [255, 10, 10],
        }
    }

    /// Human-readable colour name.
    pub fn color_name(self) -> &'static str {
        match self {
            Face::NegZ => "white",
            Face::PosZ => "yellow",
            Face::NegX => "cyan",
            Face::PosX => "green",
            Face::NegY => "blue",
            Face::PosY => "red",
        }
    }

    /// Short label of the normal, e.g. `"-z"`.
    pub fn label(self) -> &'static str {
        match self {
            Face::NegZ => "-z",
            Face::PosZ => "+z",
            Face::NegX => "-x",
            Face::PosX => "+x",
            Face::NegY => "-y",
            Face::PosY => "+y",
        }
    }

    /// The face on the other side of the cube.
    pub fn opposite(self) -> Face {
        match self {
            Face::NegZ => Face::PosZ,
            Face::PosZ => Face::NegZ,
            Face::NegX => Face::PosX,
            Face::PosX => Face::NegX,
            Face::NegY => Face::PosY,
            Face::PosY => Face::NegY,
        }
    }

    /// Indices of the four vertices, counter-clockwise about the outward normal.
    pub fn vertices(self) -> [usize; 4] {
        let (a, s) = self.axis_sign();
        let b = (a + 1) % 3;
        let c = (a + 2) % 3;
        let side = if s > 0.0 { 1usize << a } else { 0 };
        let v = |sb: bool, sc: bool| side | (usize::from(sb) << b) | (usize::from(sc) << c);
        // b × c = a, so (−,−), (+,−), (+,+), (−,+) in (b, c) winds positively about +a.
        if s > 0.0 {
            [
                v(false, false),
                v(true, false),
                v(true, true),
                v(false, true),
            ]
        } else {
            [
                v(false, false),
                v(false, true),
                v(true, true),
                v(true, false),
            ]
        }
    }
}

/// Cube geometry: an axis-aligned cube centred at the origin of its frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cube {
    /// Edge length, in the same units as the pose translation (metres when the
    /// first-frame depth is taken as 1 m).
    pub edge: f64,
}

impl Cube {
    /// A cube with edge `edge` (scene units).
    pub fn new(edge: f64) -> Self {
        Cube { edge }
    }

    /// The project's default cube for an image of height `height` px and focal
    /// length `fy` px: edge `0.15 * height / fy`, so at depth 1 it covers the same
    /// fraction of the image at any resolution.
    pub fn for_image(height: u32, fy: f64) -> Self {
        Cube {
            edge: 0.15 * f64::from(height) / fy,
        }
    }

    /// Vertex `i` (0..8) in the cube frame.
    pub fn vertex(&self, i: usize) -> Vector3<f64> {
        let h = 0.5 * self.edge;
        let s = |bit: usize| if i & bit != 0 { h } else { -h };
        Vector3::new(s(1), s(2), s(4))
    }

    /// All eight vertices in index order.
    pub fn vertices(&self) -> [Vector3<f64>; 8] {
        std::array::from_fn(|i| self.vertex(i))
    }

    /// The four vertices of `face`, in its counter-clockwise order.
    pub fn face_corners(&self, face: Face) -> [Vector3<f64>; 4] {
        face.vertices().map(|i| self.vertex(i))
    }

    /// Centre of `face` in the cube frame.
    pub fn face_center(&self, face: Face) -> Vector3<f64> {
        face.normal() * (0.5 * self.edge)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_wind_about_outward_normal() {
        let cube = Cube::new(2.0);
        for face in Face::ALL {
            let c = cube.face_corners(face);
            let n = (c[1] - c[0]).cross(&(c[2] - c[1]));
            assert!(n.dot(&face.normal()) > 0.0, "{face:?}");
            for v in c {
                assert!((v.dot(&face.normal()) - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn every_vertex_in_three_faces() {
        let mut count = [0; 8];
        for face in Face::ALL {
            for v in face.vertices() {
                count[v] += 1;
            }
        }
        assert_eq!(count, [3; 8]);
    }

    #[test]
    fn index_round_trip_and_opposites() {
        for (i, f) in Face::ALL.iter().enumerate() {
            assert_eq!(f.index(), i);
            assert_eq!(Face::from_index(i), Some(*f));
            assert_eq!(f.opposite().opposite(), *f);
            assert!((f.normal() + f.opposite().normal()).norm() < 1e-12);
        }
        assert_eq!(Face::from_index(6), None);
    }

    #[test]
    fn default_edge() {
        let c = Cube::for_image(512, 618.038_671_967_512_3);
        assert!((c.edge - 0.124_264_068_711_928_52).abs() < 1e-12);
    }
}
