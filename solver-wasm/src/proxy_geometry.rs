//! How a proxy relates to its source video: the released crop around the
//! query, the source and proxy cameras, and the query in proxy pixels.
//!
//! Generation, the command line's `--points` re-tracking and the page's
//! click on a source video all take these from here, so that a point marked
//! in any of them gives the same proxy camera (docs/generation.md lists the
//! released rules and their sources).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::{CropResize, Intrinsics};
use crate::error::SolveError;

/// The focal length of the source camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceFocal {
    /// Source pixels.
    Px(f64),
    /// The horizontal field of view of the square crop, degrees: the
    /// released default is 45° on the crop, whatever the source's size.
    CropFovDeg(f64),
}

impl Default for SourceFocal {
    fn default() -> Self {
        SourceFocal::CropFovDeg(crate::camera::DEFAULT_FOV_DEG)
    }
}

/// Where the proxy camera's principal point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PrincipalPointRule {
    /// The released pipeline's: the crop's centre `(W/2, H/2)`, or, where
    /// the source camera's principal point `c` is known (a Depth Anything 3
    /// file), `c` mapped through the crop as the released code maps it,
    /// `(c − x0) · s` (no half-pixel term).
    #[default]
    Released,
    /// The crop's centre `(W/2, H/2)` whatever the camera.
    CropCentre,
    /// The source video's centre mapped through the crop: the geometric
    /// camera of a crop of a centred source camera.
    SourceCentre,
}

/// A proxy's crop, cameras and query.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProxyGeometry {
    /// The crop from source to proxy pixels.
    pub crop: CropResize,
    /// The source video's camera: it maps onto the proxy camera through the
    /// crop, so that poses are the same in both.
    pub source_camera: Intrinsics,
    /// The proxy video's camera.
    pub proxy_camera: Intrinsics,
    /// The query in proxy pixels as the first proxy frame is rendered from
    /// it: the released rule truncates it to whole pixels
    /// ([`CropResize::released_query`]).
    pub proxy_query: [f64; 2],
}

impl ProxyGeometry {
    /// The geometry of a `size × size` proxy of a `width × height` source
    /// queried at `query` (source px): the released crop
    /// ([`CropResize::square_around`]), [`proxy_cameras`] and the released
    /// query. `known_centre`: the source camera's principal point where it
    /// is known, source px. Errors: a query outside the source, a bad focal
    /// length.
    pub fn new(
        (width, height): (u32, u32),
        query: [f64; 2],
        size: u32,
        focal: SourceFocal,
        rule: PrincipalPointRule,
        known_centre: Option<[f64; 2]>,
    ) -> Result<ProxyGeometry, SolveError> {
        check_query((width, height), query)?;
        let q = Vector2::new(query[0], query[1]);
        let crop = CropResize::square_around(width, height, q, size)?;
        let (source_camera, proxy_camera) =
            proxy_cameras((width, height), &crop, focal, rule, known_centre)?;
        let pq = crop.released_query(&q);
        Ok(ProxyGeometry {
            crop,
            source_camera,
            proxy_camera,
            proxy_query: [pq.x, pq.y],
        })
    }
}

/// Checks that `query` (px, centres at integers) lies on a `width × height`
/// video, pixel squares included.
pub fn check_query((width, height): (u32, u32), query: [f64; 2]) -> Result<(), SolveError> {
    let [u, v] = query;
    let inside = u > -0.5 && v > -0.5 && u < f64::from(width) - 0.5 && v < f64::from(height) - 0.5;
    if inside {
        Ok(())
    } else {
        Err(SolveError::InvalidInput(format!(
            "query pixel ({u}, {v}) is outside the {width}x{height} video"
        )))
    }
}

/// The source and proxy cameras of a `width × height` source cropped with
/// `crop`: the focal length from `focal`, the proxy's principal point by
/// `rule`, and a source camera that maps onto the proxy camera through the
/// crop (`source.through(crop) == proxy` up to rounding).
pub fn proxy_cameras(
    (width, height): (u32, u32),
    crop: &CropResize,
    focal: SourceFocal,
    rule: PrincipalPointRule,
    known_centre: Option<[f64; 2]>,
) -> Result<(Intrinsics, Intrinsics), SolveError> {
    let f = match focal {
        SourceFocal::Px(f) => f,
        SourceFocal::CropFovDeg(d) => {
            Intrinsics::from_fov_deg(crop.out_width, crop.out_height, d)?.fx / crop.scale().0
        }
    };
    let centred = Intrinsics::from_focal(width, height, f)?;
    let through = centred.through(crop);
    let (sx, sy) = crop.scale();
    let (cx, cy) = match (rule, known_centre) {
        (PrincipalPointRule::SourceCentre, _) => return Ok((centred, through)),
        (PrincipalPointRule::Released, Some([cx, cy])) => (
            (cx - f64::from(crop.x0)) * sx,
            (cy - f64::from(crop.y0)) * sy,
        ),
        _ => (
            0.5 * f64::from(through.width),
            0.5 * f64::from(through.height),
        ),
    };
    let proxy = Intrinsics { cx, cy, ..through };
    let c = crop.inverse(&Vector2::new(proxy.cx, proxy.cy));
    Ok((
        Intrinsics {
            cx: c.x,
            cy: c.y,
            ..centred
        },
        proxy,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The released default on a 1920×1080 source queried near its right
    /// edge: crop x0 = clip(1500 − 540) = 840, 45° on the 512 crop, the
    /// principal point at (256, 256), the query truncated.
    #[test]
    fn released_default_of_a_wide_source() {
        let g = ProxyGeometry::new(
            (1920, 1080),
            [1500.0, 300.0],
            512,
            SourceFocal::default(),
            PrincipalPointRule::Released,
            None,
        )
        .unwrap();
        assert_eq!((g.crop.x0, g.crop.y0, g.crop.width), (840, 0, 1080));
        let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
        assert_eq!(g.proxy_camera.fx, k.fx);
        assert_eq!((g.proxy_camera.cx, g.proxy_camera.cy), (256.0, 256.0));
        let s: f64 = 512.0 / 1080.0;
        assert_eq!(
            g.proxy_query,
            [((1500.0 - 840.0) * s).trunc(), (300.0 * s).trunc()]
        );
        // The source camera maps onto the proxy's through the crop.
        let back = g.source_camera.through(&g.crop);
        assert!((back.cx - 256.0).abs() < 1e-9 && (back.cy - 256.0).abs() < 1e-9);
        assert!((back.fx - k.fx).abs() < 1e-9);
    }

    #[test]
    fn principal_point_rules() {
        let size = (1280, 720);
        let q = [100.0, 600.0];
        let at = |rule, known| {
            ProxyGeometry::new(size, q, 512, SourceFocal::Px(1000.0), rule, known)
                .unwrap()
                .proxy_camera
        };
        let s = 512.0 / 720.0;
        // The centred source camera through the crop (x0 = 0, y0 = 0).
        let geo = at(PrincipalPointRule::SourceCentre, None);
        let crop = CropResize::square_around(1280, 720, Vector2::new(q[0], q[1]), 512).unwrap();
        let want = Intrinsics::from_focal(1280, 720, 1000.0)
            .unwrap()
            .through(&crop);
        assert_eq!((geo.cx, geo.cy), (want.cx, want.cy));
        assert!(geo.cx > 400.0, "{geo:?}");
        let known = at(PrincipalPointRule::Released, Some([650.0, 350.0]));
        assert!((known.cx - 650.0 * s).abs() < 1e-9, "{known:?}");
        let centre = at(PrincipalPointRule::CropCentre, Some([650.0, 350.0]));
        assert_eq!((centre.cx, centre.cy), (256.0, 256.0));
        assert!((centre.fx - 1000.0 * s).abs() < 1e-9);
    }

    #[test]
    fn a_query_outside_or_a_bad_focal_is_an_error() {
        let e = ProxyGeometry::new(
            (640, 480),
            [640.0, 10.0],
            512,
            SourceFocal::default(),
            PrincipalPointRule::Released,
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains("outside the 640x480 video"), "{e}");
        assert!(ProxyGeometry::new(
            (640, 480),
            [10.0, 10.0],
            512,
            SourceFocal::Px(-3.0),
            PrincipalPointRule::Released,
            None,
        )
        .is_err());
    }
}
