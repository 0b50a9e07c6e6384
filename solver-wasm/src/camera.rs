//! Pinhole camera in the OpenCV convention: x right, y down, z forward, pixel
//! centres at integer coordinates.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::cube::Cube;
use crate::error::SolveError;
use crate::math;

/// Pinhole intrinsics, all in pixels; `width` and `height` are the image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
}

/// Default horizontal field of view, degrees.
pub const DEFAULT_FOV_DEG: f64 = 45.0;

/// Narrowest horizontal field of view accepted, degrees: below it the focal
/// length exceeds the 1000 image widths [`Intrinsics::validate`] allows for
/// the widest images, and no proxy is rendered that way.
pub const MIN_FOV_DEG: f64 = 0.5;

/// Widest horizontal field of view accepted, degrees: a wider pinhole puts
/// the focal length below the 0.05 image widths [`Intrinsics::validate`]
/// allows, and no proxy is rendered that way.
pub const MAX_FOV_DEG: f64 = 160.0;

impl Intrinsics {
    /// Square pixels with focal length `focal` px and the principal point at
    /// `(width / 2, height / 2)` (the project's and the released code's choice).
    pub fn from_focal(width: u32, height: u32, focal: f64) -> Result<Self, SolveError> {
        let k = Intrinsics {
            fx: focal,
            fy: focal,
            cx: 0.5 * f64::from(width),
            cy: 0.5 * f64::from(height),
            width,
            height,
        };
        k.validate()?;
        Ok(k)
    }

    /// Square pixels from a horizontal field of view in degrees
    /// ([`MIN_FOV_DEG`] to [`MAX_FOV_DEG`]):
    /// `f = 0.5 * width / tan(fov / 2)`.
    pub fn from_fov_deg(width: u32, height: u32, fov_deg: f64) -> Result<Self, SolveError> {
        if !(fov_deg.is_finite() && (MIN_FOV_DEG..=MAX_FOV_DEG).contains(&fov_deg)) {
            return Err(SolveError::InvalidIntrinsics(format!(
                "horizontal field of view must be between {MIN_FOV_DEG} and {MAX_FOV_DEG} degrees, got {fov_deg}"
            )));
        }
        let f = 0.5 * f64::from(width) / math::tan(0.5 * fov_deg.to_radians());
        Self::from_focal(width, height, f)
    }

    /// Horizontal field of view, degrees.
    pub fn fov_deg(&self) -> f64 {
        2.0 * math::atan(0.5 * f64::from(self.width) / self.fx).to_degrees()
    }

    /// Checks that the numbers describe a usable camera.
    pub fn validate(&self) -> Result<(), SolveError> {
        let bad = |m: String| Err(SolveError::InvalidIntrinsics(m));
        if self.width == 0 || self.height == 0 {
            return bad(format!(
                "image size {}x{} is empty",
                self.width, self.height
            ));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !v.is_finite() || v <= 0.0 {
                return bad(format!(
                    "{name} must be a positive number of pixels, got {v}"
                ));
            }
            // Below ~0.05 px per image width or above 1000 widths the camera is absurd.
            let dim = f64::from(self.width.max(self.height));
            if v < 0.05 * dim || v > 1000.0 * dim {
                return bad(format!(
                    "{name} = {v} px is implausible for a {}x{} image",
                    self.width, self.height
                ));
            }
        }
        if !self.cx.is_finite() || !self.cy.is_finite() {
            return bad("principal point is not finite".into());
        }
        Ok(())
    }

    /// Projects a camera-frame point to pixels. Points at or behind the camera
    /// give non-finite or meaningless values; check `z > 0` first.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let iz = 1.0 / p.z;
        Vector2::new(self.fx * p.x * iz + self.cx, self.fy * p.y * iz + self.cy)
    }

    /// Ray direction through pixel `(u, v)` with z = 1.
    #[inline]
    pub fn unproject(&self, px: &Vector2<f64>) -> Vector3<f64> {
        Vector3::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy, 1.0)
    }

    /// Whether pixel `(u, v)` lies on the image (pixel squares included).
    pub fn contains(&self, px: &Vector2<f64>) -> bool {
        px.x >= -0.5
            && px.y >= -0.5
            && px.x <= f64::from(self.width) - 0.5
            && px.y <= f64::from(self.height) - 0.5
    }

    /// Intrinsics after cropping then resizing the image with `map`.
    pub fn through(&self, map: &CropResize) -> Intrinsics {
        let (sx, sy) = map.scale();
        let c = map.forward(&Vector2::new(self.cx, self.cy));
        Intrinsics {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: c.x,
            cy: c.y,
            width: map.out_width,
            height: map.out_height,
        }
    }
}

/// How a user gives the proxy camera: a horizontal field of view, a focal
/// length, or a focal length and principal point; plus the cube's edge.
/// Every field is optional (`None`: the default). It is the one camera
/// description of every shell (the command line's `--fov-deg`, `--focal`,
/// `--principal-point`; the page's `fov_deg`, `focal_px`, `principal_point`
/// keys and the viewer's `fov-deg`, `focal-px` attributes), checked by one
/// set of rules in [`CameraSpec::intrinsics`] and [`CameraSpec::cube`], so
/// that a camera one shell accepts the others accept too.
///
/// Serialised as a flat object of the fields that are set, e.g.
/// `{"fov_deg": 45.0}` (see [`CameraSpec::normalized`] for the form written
/// into track files).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct CameraSpec {
    /// Horizontal field of view, degrees ([`MIN_FOV_DEG`] to
    /// [`MAX_FOV_DEG`]). Default [`DEFAULT_FOV_DEG`] when `focal_px` is not
    /// given either. Not together with `focal_px`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fov_deg: Option<f64>,
    /// Focal length, px (square pixels): finite, positive, and between 0.05
    /// and 1000 times the image's larger side.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub focal_px: Option<f64>,
    /// Principal point `[cx, cy]`, px; needs `focal_px`. Default: the image
    /// centre. At most one image width (height) outside the image: a crop
    /// of a wide video puts it there, further out is a typing error. A proxy
    /// cropped off-centre from its source has it where the crop put the
    /// source's centre.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub principal_point: Option<[f64; 2]>,
    /// Cube edge, scene units (finite, > 0). Default `0.15 h / f`
    /// (docs/conventions.md, Cube: frame 1's cube centre at depth 1 covers the
    /// same fraction of the image at any resolution and focal length).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cube_edge: Option<f64>,
}

impl CameraSpec {
    /// A horizontal field of view, degrees.
    pub fn fov(fov_deg: f64) -> Self {
        CameraSpec {
            fov_deg: Some(fov_deg),
            ..CameraSpec::default()
        }
    }

    /// A focal length, px, with the principal point at the image centre.
    pub fn focal(focal_px: f64) -> Self {
        CameraSpec {
            focal_px: Some(focal_px),
            ..CameraSpec::default()
        }
    }

    /// A focal length and a principal point, px.
    pub fn focal_centre(focal_px: f64, cx: f64, cy: f64) -> Self {
        CameraSpec {
            focal_px: Some(focal_px),
            principal_point: Some([cx, cy]),
            ..CameraSpec::default()
        }
    }

    /// The same camera with the default made explicit: `fov_deg` =
    /// [`DEFAULT_FOV_DEG`] when neither `fov_deg` nor `focal_px` is set.
    /// Track files record this form, so that "no camera option" and
    /// "45 degrees" write the same settings from every shell.
    pub fn normalized(&self) -> Self {
        let mut c = *self;
        if c.fov_deg.is_none() && c.focal_px.is_none() {
            c.fov_deg = Some(DEFAULT_FOV_DEG);
        }
        c
    }

    /// The intrinsics of a `width × height` proxy video under this spec.
    ///
    /// Errors are [`SolveError::InvalidSetting`] naming the field at fault
    /// (`fov_deg`, `focal_px`, `principal_point`), except an empty image
    /// ([`SolveError::InvalidInput`]).
    pub fn intrinsics(&self, width: u32, height: u32) -> Result<Intrinsics, SolveError> {
        if width == 0 || height == 0 {
            return Err(SolveError::InvalidInput(format!(
                "image size {width}x{height} is empty"
            )));
        }
        let setting =
            |field: &'static str, reason: String| SolveError::InvalidSetting { field, reason };
        if self.principal_point.is_some() && self.focal_px.is_none() {
            return Err(setting(
                "principal_point",
                "a principal point needs a focal length (focal_px) too".into(),
            ));
        }
        match (self.fov_deg, self.focal_px) {
            (Some(d), Some(f)) => Err(setting(
                "focal_px",
                format!(
                    "give a field of view or a focal length, not both (fov_deg {d}, focal_px {f})"
                ),
            )),
            (Some(d), None) => Intrinsics::from_fov_deg(width, height, d)
                .map_err(|e| setting("fov_deg", e.reason())),
            (None, None) => Intrinsics::from_fov_deg(width, height, DEFAULT_FOV_DEG)
                .map_err(|e| setting("fov_deg", e.reason())),
            (None, Some(f)) => {
                if !(f.is_finite() && f > 0.0) {
                    return Err(setting(
                        "focal_px",
                        format!("focal length must be a finite number of pixels > 0, got {f}"),
                    ));
                }
                let k = Intrinsics::from_focal(width, height, f).map_err(|_| {
                    setting(
                        "focal_px",
                        format!(
                            "focal length {f} px is implausible for a {width}x{height} image \
                             (0.05 to 1000 times its larger side)"
                        ),
                    )
                })?;
                let Some([cx, cy]) = self.principal_point else {
                    return Ok(k);
                };
                let (w, h) = (f64::from(width), f64::from(height));
                if !(cx.is_finite()
                    && cy.is_finite()
                    && (-w..=2.0 * w).contains(&cx)
                    && (-h..=2.0 * h).contains(&cy))
                {
                    return Err(setting(
                        "principal_point",
                        format!(
                            "principal point ({cx}, {cy}) is more than a frame outside the \
                             {width}x{height} image"
                        ),
                    ));
                }
                Ok(Intrinsics { cx, cy, ..k })
            }
        }
    }

    /// The cube for camera `k` (from [`Self::intrinsics`]): `cube_edge`, or
    /// `0.15 h / f`. Error: a `cube_edge` that is not finite and positive
    /// ([`SolveError::InvalidSetting`] naming `cube_edge`).
    pub fn cube(&self, k: &Intrinsics) -> Result<Cube, SolveError> {
        match self.cube_edge {
            Some(e) if !(e.is_finite() && e > 0.0) => Err(SolveError::InvalidSetting {
                field: "cube_edge",
                reason: format!("cube edge must be a finite number > 0, got {e}"),
            }),
            Some(e) => Ok(Cube::new(e)),
            None => Ok(Cube::for_image(k.height, k.fy)),
        }
    }
}

/// A crop of the source image (`x0, y0, width, height` in source pixels) followed
/// by a resize to `out_width x out_height`. Pixel centres map as in bilinear
/// resampling with half-pixel centres: `u' = (u - x0 + 0.5) * sx - 0.5`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CropResize {
    /// Left column of the crop, source px.
    pub x0: u32,
    /// Top row of the crop, source px.
    pub y0: u32,
    /// Crop width, source px.
    pub width: u32,
    /// Crop height, source px.
    pub height: u32,
    /// Output width, px.
    pub out_width: u32,
    /// Output height, px.
    pub out_height: u32,
}

impl CropResize {
    /// The largest square crop of a `width x height` image around `query`,
    /// resized to `out x out`, by the released pipeline's rule: with
    /// `side = min(width, height)`, the crop starts at
    /// `x0 = floor(clip(u − side div 2, 0, width − side))` (integer division),
    /// and likewise `y0`. It is the crop the model was trained and evaluated
    /// with, so generation, the page and the overlay all use it.
    pub fn square_around(
        width: u32,
        height: u32,
        query: Vector2<f64>,
        out: u32,
    ) -> Result<Self, SolveError> {
        if width == 0 || height == 0 || out == 0 {
            return Err(SolveError::InvalidInput(format!(
                "cannot crop a {width}x{height} image to {out}x{out}"
            )));
        }
        let side = width.min(height);
        let start = |q: f64, len: u32| -> u32 {
            let s = q - f64::from(side / 2);
            s.clamp(0.0, f64::from(len - side)).floor() as u32
        };
        Ok(CropResize {
            x0: start(query.x, width),
            y0: start(query.y, height),
            width: side,
            height: side,
            out_width: out,
            out_height: out,
        })
    }

    /// The query in output pixels as the released pipeline renders the
    /// first proxy frame from it: `int((u − x0) · sx)`, truncated toward
    /// zero, likewise v. The model was trained on first frames rendered at
    /// such integer pixels, so generation uses this, not [`Self::forward`].
    pub fn released_query(&self, q: &Vector2<f64>) -> Vector2<f64> {
        let (sx, sy) = self.scale();
        Vector2::new(
            ((q.x - f64::from(self.x0)) * sx).trunc(),
            ((q.y - f64::from(self.y0)) * sy).trunc(),
        )
    }

    /// Scale factors `(sx, sy)` from source to output pixels.
    pub fn scale(&self) -> (f64, f64) {
        (
            f64::from(self.out_width) / f64::from(self.width),
            f64::from(self.out_height) / f64::from(self.height),
        )
    }

    /// Source pixel to output pixel.
    pub fn forward(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (sx, sy) = self.scale();
        Vector2::new(
            (p.x - f64::from(self.x0) + 0.5) * sx - 0.5,
            (p.y - f64::from(self.y0) + 0.5) * sy - 0.5,
        )
    }

    /// Output pixel to source pixel.
    pub fn inverse(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (sx, sy) = self.scale();
        Vector2::new(
            (p.x + 0.5) / sx - 0.5 + f64::from(self.x0),
            (p.y + 0.5) / sy - 0.5 + f64::from(self.y0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn default_focal_for_512() {
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        assert!((k.fx - 618.038_671_967_512_3).abs() < 1e-9);
        assert!((k.fov_deg() - 45.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_absurd_cameras() {
        assert!(Intrinsics::from_focal(512, 512, -1.0).is_err());
        assert!(Intrinsics::from_focal(512, 512, f64::NAN).is_err());
        assert!(Intrinsics::from_focal(0, 512, 500.0).is_err());
        assert!(Intrinsics::from_focal(512, 512, 1e9).is_err());
        assert!(Intrinsics::from_fov_deg(512, 512, 0.0).is_err());
        assert!(Intrinsics::from_fov_deg(512, 512, 180.0).is_err());
    }

    #[test]
    fn square_crop_keeps_query_central() {
        let m = CropResize::square_around(1920, 1080, Vector2::new(1000.0, 500.0), 512).unwrap();
        assert_eq!((m.width, m.height, m.y0), (1080, 1080, 0));
        let centre = f64::from(m.x0) + 0.5 * f64::from(m.width - 1);
        assert!((centre - 1000.0).abs() <= 0.5, "{m:?}");
        let m = CropResize::square_around(1920, 1080, Vector2::new(1500.0, 500.0), 512).unwrap();
        assert_eq!(m.x0, 840);
        let m = CropResize::square_around(1920, 1080, Vector2::new(100.0, 500.0), 512).unwrap();
        assert_eq!(m.x0, 0);
        let m = CropResize::square_around(1920, 1080, Vector2::new(1919.0, 500.0), 512).unwrap();
        assert_eq!(m.x0, 840);
        // The released rule: x0 = u − side div 2, floored; an even side puts
        // the query on the right-hand one of the two central columns.
        let m = CropResize::square_around(1920, 1080, Vector2::new(1000.0, 500.0), 512).unwrap();
        assert_eq!(m.x0, 460);
        let m = CropResize::square_around(1920, 1080, Vector2::new(1000.7, 500.0), 512).unwrap();
        assert_eq!(m.x0, 460);
        let m = CropResize::square_around(720, 1280, Vector2::new(300.0, 999.0), 512).unwrap();
        assert_eq!((m.x0, m.y0, m.width), (0, 560, 720));
        let m = CropResize::square_around(721, 1280, Vector2::new(0.2, 359.5), 512).unwrap();
        assert_eq!((m.x0, m.y0), (0, 0));
        // The released query: (660 · 512/1080, 300 · 512/1080) truncated.
        let m = CropResize::square_around(1920, 1080, Vector2::new(1500.0, 300.0), 512).unwrap();
        let q = m.released_query(&Vector2::new(1500.0, 300.0));
        assert_eq!((q.x, q.y), (312.0, 142.0));
    }

    /// One set of rules whatever the shell: each refusal names its field.
    #[test]
    fn camera_spec_validates_and_names_the_field() {
        let field = |c: CameraSpec| match c.intrinsics(512, 384) {
            Err(SolveError::InvalidSetting { field, reason }) => {
                assert!(!reason.is_empty() && !reason.contains('\n'));
                field
            }
            other => panic!("{c:?}: {other:?}"),
        };
        assert_eq!(field(CameraSpec::fov(0.4)), "fov_deg");
        assert_eq!(field(CameraSpec::fov(160.1)), "fov_deg");
        assert_eq!(field(CameraSpec::fov(f64::NAN)), "fov_deg");
        assert_eq!(field(CameraSpec::focal(-1.0)), "focal_px");
        assert_eq!(field(CameraSpec::focal(f64::INFINITY)), "focal_px");
        assert_eq!(field(CameraSpec::focal(1e9)), "focal_px");
        assert_eq!(
            field(CameraSpec::focal_centre(500.0, 9000.0, 1.0)),
            "principal_point"
        );
        assert_eq!(
            field(CameraSpec::focal_centre(500.0, 1.0, f64::NAN)),
            "principal_point"
        );
        let both = CameraSpec {
            fov_deg: Some(45.0),
            focal_px: Some(500.0),
            ..CameraSpec::default()
        };
        assert_eq!(field(both), "focal_px");
        let pp_alone = CameraSpec {
            principal_point: Some([1.0, 2.0]),
            ..CameraSpec::default()
        };
        assert_eq!(field(pp_alone), "principal_point");
        // The bounds themselves are accepted; a frame outside is too.
        for ok in [
            CameraSpec::fov(MIN_FOV_DEG),
            CameraSpec::fov(MAX_FOV_DEG),
            CameraSpec::focal_centre(500.0, -512.0, 768.0),
        ] {
            ok.intrinsics(512, 384).unwrap();
        }
        let k = CameraSpec::default().intrinsics(512, 384).unwrap();
        assert_eq!(
            k,
            Intrinsics::from_fov_deg(512, 384, DEFAULT_FOV_DEG).unwrap()
        );
        let k = CameraSpec::focal_centre(500.0, 100.0, 50.0)
            .intrinsics(512, 384)
            .unwrap();
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (500.0, 500.0, 100.0, 50.0));
        assert!(CameraSpec::default().intrinsics(0, 10).is_err());
        // The cube: the default edge, or a positive one.
        assert!(
            (CameraSpec::default().cube(&k).unwrap().edge - 0.15 * 384.0 / 500.0).abs() < 1e-15
        );
        let bad = CameraSpec {
            cube_edge: Some(0.0),
            ..CameraSpec::default()
        };
        assert!(matches!(
            bad.cube(&k),
            Err(SolveError::InvalidSetting {
                field: "cube_edge",
                ..
            })
        ));
    }

    #[test]
    fn camera_spec_serialises_the_fields_that_are_set() {
        let text = serde_json::to_string(&CameraSpec::default().normalized()).unwrap();
        assert_eq!(text, r#"{"fov_deg":45.0}"#);
        let c: CameraSpec =
            serde_json::from_str(r#"{"focal_px": 600, "principal_point": [1, 2]}"#).unwrap();
        assert_eq!(c, CameraSpec::focal_centre(600.0, 1.0, 2.0));
        assert_eq!(c.normalized(), c);
    }

    proptest! {
        #[test]
        fn project_unproject_round_trip(u in -100.0..700.0f64, v in -100.0..700.0f64, z in 0.1..50.0f64, f in 100.0..3000.0f64) {
            let k = Intrinsics::from_focal(640, 480, f).unwrap();
            let ray = k.unproject(&Vector2::new(u, v));
            let p = k.project(&(ray * z));
            prop_assert!((p.x - u).abs() < 1e-9 && (p.y - v).abs() < 1e-9);
        }

        #[test]
        fn crop_maps_projections_consistently(
            x in -1.0..1.0f64, y in -1.0..1.0f64, z in 1.0..5.0f64,
            qx in 0.0..1919.0f64, qy in 0.0..1079.0f64,
        ) {
            let k = Intrinsics::from_fov_deg(1920, 1080, 60.0).unwrap();
            let m = CropResize::square_around(1920, 1080, Vector2::new(qx, qy), 512).unwrap();
            let k2 = k.through(&m);
            let p = Vector3::new(x, y, z);
            let a = m.forward(&k.project(&p));
            let b = k2.project(&p);
            prop_assert!((a - b).norm() < 1e-9);
            let back = m.inverse(&a);
            prop_assert!((back - k.project(&p)).norm() < 1e-9);
        }
    }
}
