//! Geometry of the trajectory view, independent of any GPU API: the orbit
//! camera and the coloured vertices of one frame of the view (clip space).
//!
//! Vertices are transformed on the CPU: a view holds a few thousand of them,
//! and doing without uniforms and bind groups keeps the GPU side identical on
//! WebGPU and WebGL2.

/// One vertex as the shaders read it: clip-space position and RGBA colour.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct Vertex {
    /// Clip-space position (wgpu convention: z in 0..w).
    pub pos: [f32; 4],
    /// Colour, in the colour space of the target (see [`Scene::linear_output`]).
    pub color: [f32; 4],
}

/// Bytes per [`Vertex`].
pub const VERTEX_BYTES: usize = 32;

type V3 = [f32; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, s: f32) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn normalize(a: V3) -> V3 {
    let n = dot(a, a).sqrt();
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        a
    }
}

/// Row-major 3×3 rotation times a vector.
fn rot(r: &[f32; 9], v: V3) -> V3 {
    [
        r[0] * v[0] + r[1] * v[1] + r[2] * v[2],
        r[3] * v[0] + r[4] * v[1] + r[5] * v[2],
        r[6] * v[0] + r[7] * v[1] + r[8] * v[2],
    ]
}

/// Perspective projection of an orbit camera, row-major 4×4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    m: [[f32; 4]; 4],
    eye: V3,
}

impl Camera {
    /// Camera at `eye` looking at `target` with `up` roughly up, vertical
    /// field of view `fovy` (radians), `aspect` = width / height.
    pub fn look_at(
        eye: V3,
        target: V3,
        up: V3,
        fovy: f32,
        aspect: f32,
        near: f32,
        far: f32,
    ) -> Self {
        let f = normalize(sub(target, eye));
        let s = normalize(cross(f, up));
        let u = cross(s, f);
        let t = 1.0 / (0.5 * fovy).tan();
        // View: rows s, u, -f (right-handed, looking down -z); projection to
        // wgpu's clip space with depth in 0..1.
        let a = far / (near - far);
        let b = near * far / (near - far);
        let view = [
            [s[0], s[1], s[2], -dot(s, eye)],
            [u[0], u[1], u[2], -dot(u, eye)],
            [-f[0], -f[1], -f[2], dot(f, eye)],
        ];
        let p = [t / aspect, t, a, b];
        let m = [
            [
                p[0] * view[0][0],
                p[0] * view[0][1],
                p[0] * view[0][2],
                p[0] * view[0][3],
            ],
            [
                p[1] * view[1][0],
                p[1] * view[1][1],
                p[1] * view[1][2],
                p[1] * view[1][3],
            ],
            [
                p[2] * view[2][0],
                p[2] * view[2][1],
                p[2] * view[2][2],
                p[2] * view[2][3] + p[3],
            ],
            [-view[2][0], -view[2][1], -view[2][2], -view[2][3]],
        ];
        Camera { m, eye }
    }

    /// Clip-space position of a world point.
    pub fn clip(&self, p: V3) -> [f32; 4] {
        let r = |i: usize| {
            self.m[i][0] * p[0] + self.m[i][1] * p[1] + self.m[i][2] * p[2] + self.m[i][3]
        };
        [r(0), r(1), r(2), r(3)]
    }

    /// Where the camera is.
    pub fn eye(&self) -> V3 {
        self.eye
    }
}

/// What the view shows: a pose track (cube → camera of the proxy video,
/// OpenCV axes) and the cube's geometry as the solver defines it.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// Cube centre per frame.
    pub positions: Vec<V3>,
    /// Rotation per frame, row-major.
    pub rotations: Vec<[f32; 9]>,
    /// Frames flagged suspect (drawn in a warning colour on the path).
    pub suspect: Vec<bool>,
    /// Frames that start a new window of a chained track, each marked on the
    /// path by a cross, so a jump at a window seam is told from motion.
    pub boundaries: Vec<usize>,
    /// Cube edge, scene units.
    pub edge: f32,
    /// The eight vertices of the unit cube.
    pub unit_vertices: [V3; 8],
    /// Vertex indices of each face, counter-clockwise about its outward normal.
    pub faces: [[usize; 4]; 6],
    /// sRGB colour of each face, 0..1.
    pub colors: [V3; 6],
    /// Frame shown as the solid cube.
    pub frame: usize,
    /// Orbit angles about the track's centre, radians.
    pub yaw: f32,
    /// Elevation, radians.
    pub pitch: f32,
    /// Distance multiplier (1 frames the whole track).
    pub zoom: f32,
    /// Whether the target stores linear colour (an sRGB surface format), so
    /// colours are decoded before they are written.
    pub linear_output: bool,
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The view's geometry for one redraw.
#[derive(Debug, Default)]
pub struct Geometry {
    /// Triangle list.
    pub triangles: Vec<Vertex>,
    /// Line list.
    pub lines: Vec<Vertex>,
}

impl Scene {
    /// A scene with no track and a default orbit.
    pub fn new() -> Self {
        Scene {
            yaw: 0.6,
            pitch: 0.35,
            zoom: 1.0,
            edge: 0.1,
            ..Default::default()
        }
    }

    fn color(&self, c: V3, a: f32) -> [f32; 4] {
        if self.linear_output {
            [
                srgb_to_linear(c[0]),
                srgb_to_linear(c[1]),
                srgb_to_linear(c[2]),
                a,
            ]
        } else {
            [c[0], c[1], c[2], a]
        }
    }

    /// Centre and radius of what should be in view: the track and the
    /// proxy camera at the origin.
    fn bounds(&self) -> (V3, f32) {
        if self.positions.is_empty() {
            return ([0.0, 0.0, 1.0], 1.0);
        }
        let n = self.positions.len() as f32;
        let c = scale(
            self.positions.iter().fold([0.0; 3], |a, p| add(a, *p)),
            1.0 / n,
        );
        let r = self
            .positions
            .iter()
            .map(|p| dot(sub(*p, c), sub(*p, c)).sqrt())
            .fold(0.0f32, f32::max);
        (c, r.max(2.0 * self.edge))
    }

    /// The orbit camera for a `width × height` target.
    pub fn camera(&self, width: u32, height: u32) -> Camera {
        let (c, r) = self.bounds();
        let d = 3.2 * r * self.zoom.max(0.05);
        // Orbit about the centre; "up" is −y in the OpenCV frame, and yaw 0
        // looks along +z like the proxy camera.
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.clamp(-1.5, 1.5).sin_cos();
        let dir = [sy * cp, -sp, cy * cp];
        let eye = sub(c, scale(dir, d));
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        Camera::look_at(eye, c, [0.0, -1.0, 0.0], 0.8, aspect, 0.01 * d, 10.0 * d)
    }

    /// Vertices of the view: the solid cube of the current frame with its
    /// axes, faint wireframes of a few other frames, the path of the centre
    /// (blue to orange in time, red where suspect) and the proxy camera.
    pub fn geometry(&self, width: u32, height: u32) -> Geometry {
        let cam = self.camera(width, height);
        let mut g = Geometry::default();
        let n = self.positions.len().min(self.rotations.len());
        let line = |g: &mut Geometry, a: V3, b: V3, col: [f32; 4]| {
            g.lines.push(Vertex {
                pos: cam.clip(a),
                color: col,
            });
            g.lines.push(Vertex {
                pos: cam.clip(b),
                color: col,
            });
        };
        let corners = |i: usize| -> [V3; 8] {
            let r = &self.rotations[i];
            let t = self.positions[i];
            self.unit_vertices
                .map(|v| add(rot(r, scale(v, self.edge)), t))
        };

        // The proxy camera: a small frustum at the origin looking along +z.
        let (_, radius) = self.bounds();
        let s = 0.25 * radius.max(self.edge);
        let gray = self.color([0.6, 0.6, 0.65], 1.0);
        let fr = [
            [-s, -s, 2.0 * s],
            [s, -s, 2.0 * s],
            [s, s, 2.0 * s],
            [-s, s, 2.0 * s],
        ];
        for i in 0..4 {
            line(&mut g, [0.0; 3], fr[i], gray);
            line(&mut g, fr[i], fr[(i + 1) % 4], gray);
        }

        for i in 1..n {
            let k = i as f32 / (n - 1).max(1) as f32;
            let c = if self.suspect.get(i).copied().unwrap_or(false) {
                self.color([0.95, 0.2, 0.2], 1.0)
            } else {
                self.color([0.2 + 0.8 * k, 0.5, 1.0 - 0.8 * k], 1.0)
            };
            line(&mut g, self.positions[i - 1], self.positions[i], c);
        }
        let white = self.color([1.0, 1.0, 1.0], 1.0);
        let arm = 0.4 * self.edge;
        for &b in self.boundaries.iter().filter(|&&b| b < n) {
            let p = self.positions[b];
            for a in 0..3 {
                let mut d = [0.0; 3];
                d[a] = arm;
                line(&mut g, sub(p, d), add(p, d), white);
            }
        }
        if n == 0 {
            return g;
        }
        let step = (n / 8).max(1);
        let ghost = self.color([0.45, 0.45, 0.5], 1.0);
        for i in (0..n).step_by(step) {
            if i == self.frame {
                continue;
            }
            let v = corners(i);
            for f in &self.faces {
                for e in 0..4 {
                    line(&mut g, v[f[e]], v[f[(e + 1) % 4]], ghost);
                }
            }
        }

        let cur = self.frame.min(n - 1);
        let v = corners(cur);
        let r = &self.rotations[cur];
        let t = self.positions[cur];
        for (fi, f) in self.faces.iter().enumerate() {
            // Flat colours with a little shading by the view angle, so the
            // cube reads as a solid rather than a hexagon.
            let normal = rot(
                r,
                normalize(cross(
                    sub(self.unit_vertices[f[1]], self.unit_vertices[f[0]]),
                    sub(self.unit_vertices[f[2]], self.unit_vertices[f[1]]),
                )),
            );
            let centre = scale(f.iter().fold([0.0; 3], |a, &i| add(a, v[i])), 0.25);
            let to_eye = normalize(sub(cam.eye(), centre));
            let shade = 0.55 + 0.45 * dot(normal, to_eye).abs();
            let c = self.color(scale(self.colors[fi], shade), 1.0);
            for tri in [[0, 1, 2], [0, 2, 3]] {
                for k in tri {
                    g.triangles.push(Vertex {
                        pos: cam.clip(v[f[k]]),
                        color: c,
                    });
                }
            }
        }
        let axis = 0.9 * self.edge;
        for (a, col) in [[1.0, 0.15, 0.15], [0.15, 0.85, 0.15], [0.2, 0.4, 1.0]]
            .iter()
            .enumerate()
        {
            let mut d = [0.0; 3];
            d[a] = axis;
            line(&mut g, t, add(t, rot(r, d)), self.color(*col, 1.0));
        }
        g
    }
}

/// Little-endian bytes of vertices, as the vertex buffers take them.
pub fn vertex_bytes(v: &[Vertex]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * VERTEX_BYTES);
    for x in v {
        for f in x.pos.iter().chain(x.color.iter()) {
            out.extend_from_slice(&f.to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_cube() -> ([V3; 8], [[usize; 4]; 6]) {
        // The solver's numbering: bit 0 is x, bit 1 y, bit 2 z.
        let v = std::array::from_fn(|i| {
            let s = |b: usize| if i & b != 0 { 0.5 } else { -0.5 };
            [s(1), s(2), s(4)]
        });
        let f = [
            [0, 2, 6, 4],
            [1, 5, 7, 3],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 1, 3, 2],
            [4, 6, 7, 5],
        ];
        (v, f)
    }

    #[test]
    fn camera_puts_target_in_the_middle_and_in_depth_range() {
        let c = Camera::look_at(
            [0.0, 0.0, -2.0],
            [0.0, 0.0, 1.0],
            [0.0, -1.0, 0.0],
            0.8,
            1.0,
            0.1,
            10.0,
        );
        let p = c.clip([0.0, 0.0, 1.0]);
        assert!(p[0].abs() < 1e-6 && p[1].abs() < 1e-6);
        let z = p[2] / p[3];
        assert!(z > 0.0 && z < 1.0, "{z}");
        // Nearer points get smaller depth.
        let q = c.clip([0.0, 0.0, 0.0]);
        assert!(q[2] / q[3] < z);
        // "Up" (−y in OpenCV) goes up on screen.
        let u = c.clip([0.0, -0.5, 1.0]);
        assert!(u[1] / u[3] > 0.0);
    }

    #[test]
    fn geometry_has_a_solid_cube_and_a_path() {
        let (v, f) = unit_cube();
        let mut s = Scene::new();
        s.unit_vertices = v;
        s.faces = f;
        s.colors = [[1.0; 3]; 6];
        s.edge = 0.1;
        s.positions = (0..10).map(|i| [0.01 * i as f32, 0.0, 1.0]).collect();
        s.rotations = vec![[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]; 10];
        s.frame = 3;
        let g = s.geometry(400, 300);
        assert_eq!(g.triangles.len(), 36);
        assert!(g.lines.len() >= 2 * 9);
        assert!(g.triangles.iter().all(|v| v.pos[3] > 0.0));
        assert_eq!(vertex_bytes(&g.lines).len(), g.lines.len() * VERTEX_BYTES);
        // A window boundary adds one cross (three segments); one past the
        // track's end adds nothing.
        s.boundaries = vec![4, 10];
        assert_eq!(s.geometry(400, 300).lines.len(), g.lines.len() + 6);
    }
}
