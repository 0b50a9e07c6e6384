//! How a proxy relates to its source video: the released crop around the
//! query, the source and proxy cameras, and the query in proxy pixels.
//!
//! Generation, the command line's `--points` re-tracking and the page's
//! click on a source video all take these from here, so that a point marked
//! in any of them gives the same proxy camera (docs/generation.md lists the
//! released rules and their sources). Tracks move between the two cameras
//! here too ([`track_in_source`], [`track_in_proxy`]), and the geometry of a
//! finished track is recovered here ([`ProxyGeometry::of_source_track`],
//! [`ProxyGeometry::of_proxy_track`]), so that every shell maps them alike.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::{CropResize, Intrinsics};
use crate::error::SolveError;
use crate::track_file::TrackFile;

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

    /// The geometry of a track in the source camera (as `generate --track`
    /// writes it: [`track_in_source`]) of a `width × height` proxy. The crop
    /// is the one released crop ([`CropResize::square_around`]) whose
    /// released query maps back onto the track's query; the proxy camera is
    /// the source camera through it, with a principal point within 1e-9 px
    /// of the proxy's centre taken as the centre (the released default), so
    /// that re-solving the proxy reproduces the track bit for bit. Errors: a
    /// track without a query, a proxy that is not square, or a track no
    /// released crop of this proxy size explains.
    pub fn of_source_track(
        tf: &TrackFile,
        (width, height): (u32, u32),
    ) -> Result<ProxyGeometry, SolveError> {
        let k: Intrinsics = tf.intrinsics.into();
        k.validate()?;
        if width != height || width == 0 {
            return Err(SolveError::InvalidInput(format!(
                "the proxy is {width}x{height}: a proxy generated from a source video is square"
            )));
        }
        let Some(q) = tf.query else {
            return Err(SolveError::InvalidInput(
                "the track has no query pixel, so the crop of its proxy is unknown".into(),
            ));
        };
        let side = k.width.min(k.height);
        let axis = |q: f64, len: u32, name: &str| -> Result<(u32, f64), SolveError> {
            let found = crop_starts(q, len, side, width);
            match found.as_slice() {
                [one] => Ok(*one),
                _ => Err(SolveError::InvalidInput(format!(
                    "the track's query {name} = {q} (a {}x{} camera) is {} of a {width}x{width} \
                     proxy by the released crop: is the track in the source's camera, as \
                     `proxypose generate --track` writes it?",
                    k.width,
                    k.height,
                    if found.is_empty() {
                        "no query pixel"
                    } else {
                        "more than one query pixel"
                    }
                ))),
            }
        };
        let (x0, pu) = axis(q[0], k.width, "u")?;
        let (y0, pv) = axis(q[1], k.height, "v")?;
        let crop = CropResize {
            x0,
            y0,
            width: side,
            height: side,
            out_width: width,
            out_height: height,
        };
        let mut proxy = k.through(&crop);
        let centre = 0.5 * f64::from(width);
        for c in [&mut proxy.cx, &mut proxy.cy] {
            if (*c - centre).abs() < 1e-9 {
                *c = centre;
            }
        }
        Ok(ProxyGeometry {
            crop,
            source_camera: k,
            proxy_camera: proxy,
            proxy_query: [pu, pv],
        })
    }

    /// The geometry of a track in the proxy camera (as `proxypose track`
    /// writes it) of a proxy generated from a `width × height` source
    /// queried at `query` (source px): the released crop around `query`, the
    /// track's camera as the proxy's and the source camera that maps onto it
    /// through the crop. Errors: a query outside the source, a proxy that
    /// is not square, or a track whose query is more than a proxy pixel
    /// from where `query` lands (the proxy was cut around another point).
    pub fn of_proxy_track(
        tf: &TrackFile,
        (width, height): (u32, u32),
        query: [f64; 2],
    ) -> Result<ProxyGeometry, SolveError> {
        let proxy: Intrinsics = tf.intrinsics.into();
        proxy.validate()?;
        if proxy.width != proxy.height {
            return Err(SolveError::InvalidInput(format!(
                "the track is in a {}x{} camera: a proxy generated from a source video is square",
                proxy.width, proxy.height
            )));
        }
        check_query((width, height), query)?;
        let q = Vector2::new(query[0], query[1]);
        let crop = CropResize::square_around(width, height, q, proxy.width)?;
        let pq = crop.released_query(&q);
        if let Some([u, v]) = tf.query {
            if (u - pq.x).abs() > 1.0 || (v - pq.y).abs() > 1.0 {
                return Err(SolveError::InvalidInput(format!(
                    "the source query ({}, {}) lands at ({}, {}) in the proxy, but the track's \
                     query is ({u}, {v}): the proxy was cut around another point",
                    query[0], query[1], pq.x, pq.y
                )));
            }
        }
        Ok(ProxyGeometry {
            crop,
            source_camera: source_camera(&proxy, &crop, (width, height)),
            proxy_camera: proxy,
            proxy_query: [pq.x, pq.y],
        })
    }

    /// A track in this proxy's camera expressed in the source camera
    /// ([`track_in_source`]).
    pub fn track_in_source(&self, tf: &TrackFile) -> TrackFile {
        track_in_source(tf, &self.crop, &self.source_camera)
    }

    /// A track in the source camera expressed in this proxy's camera
    /// ([`track_in_proxy`]).
    pub fn track_in_proxy(&self, tf: &TrackFile) -> TrackFile {
        track_in_proxy(tf, &self.crop, &self.proxy_camera)
    }
}

/// The camera of a `width × height` source whose `crop` gave a proxy with
/// camera `proxy`: the crop and resize move pixels, not the camera frame,
/// so the same poses project alike in both.
pub fn source_camera(
    proxy: &Intrinsics,
    crop: &CropResize,
    (width, height): (u32, u32),
) -> Intrinsics {
    let (sx, sy) = crop.scale();
    let c = crop.inverse(&Vector2::new(proxy.cx, proxy.cy));
    Intrinsics {
        fx: proxy.fx / sx,
        fy: proxy.fy / sy,
        cx: c.x,
        cy: c.y,
        width,
        height,
    }
}

/// The crop starts `x0` along one axis (source length `len`, crop `side`,
/// proxy `out` px) whose released query maps back onto `q`, with that
/// query: `q` must be `crop.inverse` of a whole proxy pixel, and some source
/// pixel must give both that pixel ([`CropResize::released_query`]) and the
/// start ([`CropResize::square_around`]).
fn crop_starts(q: f64, len: u32, side: u32, out: u32) -> Vec<(u32, f64)> {
    let s = f64::from(out) / f64::from(side);
    let half = f64::from(side / 2);
    let mut found = vec![];
    for x0 in 0..=len - side {
        let x = f64::from(x0);
        let p = (q - x + 0.5) * s - 0.5;
        let r = p.round();
        // A proxy enlarged more than twice can put the query of a source
        // pixel's left half a whole pixel before its first column.
        if (p - r).abs() > 1e-6 || r < -(0.5 * s).ceil() || r >= f64::from(out) {
            continue;
        }
        // Source pixels whose released query is r (truncation towards zero).
        let (lo, hi) = if r > 0.0 {
            (x + r / s, x + (r + 1.0) / s)
        } else if r == 0.0 {
            (x - 1.0 / s, x + 1.0 / s)
        } else {
            (x + (r - 1.0) / s, x + r / s)
        };
        // Source pixels whose crop starts at x0.
        let (lo2, hi2) = if len == side {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else if x0 == 0 {
            (f64::NEG_INFINITY, half + 1.0)
        } else if x0 == len - side {
            (x + half, f64::INFINITY)
        } else {
            (x + half, x + half + 1.0)
        };
        // Both sets are half-open intervals (truncation and floor), so
        // intervals that only touch share no pixel.
        let lo = lo.max(lo2).max(-0.5);
        let hi = hi.min(hi2).min(f64::from(len) - 0.5);
        if lo < hi - 1e-9 {
            found.push((x0, r));
        }
    }
    found
}

/// A track of the proxy video (in proxy pixels) expressed in the source
/// video's camera. Poses are unchanged (the crop and resize move pixels, not
/// the camera frame); the intrinsics, the query, the registration offset
/// and every detected corner and area are mapped back through `crop`.
pub fn track_in_source(tf: &TrackFile, crop: &CropResize, source: &Intrinsics) -> TrackFile {
    map_track(tf, crop, source, false)
}

/// The inverse of [`track_in_source`]: a track in the source camera
/// expressed in the proxy camera `proxy`, every pixel mapped forward
/// through `crop`.
pub fn track_in_proxy(tf: &TrackFile, crop: &CropResize, proxy: &Intrinsics) -> TrackFile {
    map_track(tf, crop, proxy, true)
}

/// `tf` in camera `k`: pixels mapped through `crop` (`forward`: source to
/// proxy), lengths and areas scaled with them.
fn map_track(tf: &TrackFile, crop: &CropResize, k: &Intrinsics, forward: bool) -> TrackFile {
    let (sx, sy) = crop.scale();
    let px = |p: [f64; 2]| {
        let p = Vector2::new(p[0], p[1]);
        let v = if forward {
            crop.forward(&p)
        } else {
            crop.inverse(&p)
        };
        [v.x, v.y]
    };
    let len = |v: f64, s: f64| if forward { v * s } else { v / s };
    let mut out = tf.clone();
    out.intrinsics = (*k).into();
    out.query = tf.query.map(px);
    out.registration_px = [
        len(tf.registration_px[0], sx),
        len(tf.registration_px[1], sy),
    ];
    out.silhouette_shift_px = len(tf.silhouette_shift_px, sx);
    for f in &mut out.frames {
        for face in &mut f.corners {
            face.corners = face.corners.map(px);
            face.area = len(face.area, sx * sy);
        }
    }
    out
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

    /// A proxy-camera track of `g`'s proxy: one frame with one face.
    fn proxy_track(g: &ProxyGeometry) -> TrackFile {
        let k = g.proxy_camera;
        serde_json::from_value(serde_json::json!({
            "format": "proxypose.track/1",
            "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                           "width": k.width, "height": k.height},
            "cube_edge": 0.12, "query": g.proxy_query,
            "registration_px": [0.25, -0.5], "silhouette_shift_px": 0.3,
            "frames": [{"index": 0, "status": "detected",
                "R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0.01, -0.02, 1.0],
                "faces": 1, "rms_px": 0.1,
                "corners": [{"face": "-z", "color": "white", "area": 900.5, "refined": true,
                    "corners": [[100.5, 120.25], [130.0, 121.0], [131.0, 150.0], [99.0, 149.5]]}]}]
        }))
        .unwrap()
    }

    fn close(a: &Intrinsics, b: &Intrinsics, tol: f64) -> bool {
        (a.width, a.height) == (b.width, b.height)
            && [a.fx - b.fx, a.fy - b.fy, a.cx - b.cx, a.cy - b.cy]
                .iter()
                .all(|d| d.abs() <= tol)
    }

    /// Proxy track → source track (as `generate --track` writes it) →
    /// geometry: the generation's crop and query exactly, its proxy camera
    /// to 1e-9 (exactly for the released default), and the track back.
    #[test]
    fn a_source_track_gives_back_its_proxy_geometry() {
        let cases = [
            (
                (1920, 1080),
                [1500.0, 300.0],
                PrincipalPointRule::Released,
                None,
            ),
            (
                (1920, 1080),
                [961.3, 540.7],
                PrincipalPointRule::Released,
                None,
            ),
            (
                (1920, 1080),
                [20.0, 1000.0],
                PrincipalPointRule::SourceCentre,
                None,
            ),
            (
                (720, 1280),
                [300.0, 999.0],
                PrincipalPointRule::CropCentre,
                None,
            ),
            (
                (721, 1281),
                [360.2, 640.9],
                PrincipalPointRule::Released,
                None,
            ),
            (
                (1280, 720),
                [640.0, 360.0],
                PrincipalPointRule::Released,
                Some([650.0, 350.0]),
            ),
            (
                (768, 512),
                [596.95, 218.97],
                PrincipalPointRule::Released,
                None,
            ),
            (
                (512, 512),
                [100.0, 400.0],
                PrincipalPointRule::Released,
                None,
            ),
        ];
        for (size, q, rule, known) in cases {
            let g = ProxyGeometry::new(size, q, 512, SourceFocal::default(), rule, known).unwrap();
            let pt = proxy_track(&g);
            let st = g.track_in_source(&pt);
            assert_eq!((st.intrinsics.width, st.intrinsics.height), size);
            let r = ProxyGeometry::of_source_track(&st, (512, 512)).unwrap();
            assert_eq!(r.crop, g.crop, "{size:?} {q:?}");
            assert_eq!(r.proxy_query, g.proxy_query, "{size:?} {q:?}");
            assert_eq!(r.source_camera, g.source_camera);
            assert!(close(&r.proxy_camera, &g.proxy_camera, 1e-9), "{r:?} {g:?}");
            if known.is_none() && rule != PrincipalPointRule::SourceCentre {
                assert_eq!(
                    r.proxy_camera, g.proxy_camera,
                    "the released camera, bit for bit"
                );
            }
            let back = r.track_in_proxy(&st);
            assert_eq!(back.query, Some(g.proxy_query));
            let (a, b) = (&back.frames[0].corners[0], &pt.frames[0].corners[0]);
            for (p, q) in a.corners.iter().zip(&b.corners) {
                assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9);
            }
            assert!((a.area - b.area).abs() < 1e-9);
            assert!((back.registration_px[1] - pt.registration_px[1]).abs() < 1e-12);
            assert!((back.silhouette_shift_px - pt.silhouette_shift_px).abs() < 1e-12);
            // And from the proxy track with the source query.
            let p = ProxyGeometry::of_proxy_track(&pt, size, q).unwrap();
            assert_eq!((p.crop, p.proxy_query), (g.crop, g.proxy_query));
            assert!(close(&p.source_camera, &g.source_camera, 1e-9));
            let again = p.track_in_source(&pt);
            assert_eq!(again.query, st.query);
        }
    }

    #[test]
    fn tracks_no_released_crop_explains_are_refused() {
        let g = ProxyGeometry::new(
            (1920, 1080),
            [1500.0, 300.0],
            512,
            SourceFocal::default(),
            PrincipalPointRule::Released,
            None,
        )
        .unwrap();
        let st = g.track_in_source(&proxy_track(&g));
        let e = ProxyGeometry::of_source_track(&st, (512, 384)).unwrap_err();
        assert!(e.to_string().contains("is square"), "{e}");
        // Another proxy size puts the query on no whole pixel.
        let e = ProxyGeometry::of_source_track(&st, (500, 500)).unwrap_err();
        assert!(e.to_string().contains("no query pixel"), "{e}");
        // A track shifted by hand, not cropped: no crop explains it.
        let mut shifted = st.clone();
        shifted.query = Some([1500.3, 300.0]);
        assert!(ProxyGeometry::of_source_track(&shifted, (512, 512)).is_err());
        let mut none = st.clone();
        none.query = None;
        let e = ProxyGeometry::of_source_track(&none, (512, 512)).unwrap_err();
        assert!(e.to_string().contains("no query pixel"), "{e}");
        // A source query the proxy was not cut around.
        let e = ProxyGeometry::of_proxy_track(&proxy_track(&g), (1920, 1080), [200.0, 300.0])
            .unwrap_err();
        assert!(e.to_string().contains("another point"), "{e}");
        let e = ProxyGeometry::of_proxy_track(&proxy_track(&g), (1920, 1080), [1920.0, 3.0])
            .unwrap_err();
        assert!(e.to_string().contains("outside"), "{e}");
    }

    /// Queries on a fine grid across sources whose crops scale by 1/2 and
    /// by odd ratios, each recovered: a query at the edge of a proxy pixel
    /// (e.g. u = 256.15 on a 534-px source cut to 256) has one crop.
    #[test]
    fn queries_across_the_frame_are_recovered() {
        for (w, h, out) in [
            (534u32, 512u32, 256u32),
            (1920, 1080, 512),
            (720, 1280, 512),
            (333, 300, 832),
        ] {
            let mut u = -0.49;
            while u < f64::from(w) - 0.5 {
                let q = [u, 0.37 * f64::from(h)];
                let g = ProxyGeometry::new(
                    (w, h),
                    q,
                    out,
                    SourceFocal::default(),
                    PrincipalPointRule::Released,
                    None,
                )
                .unwrap();
                let st = g.track_in_source(&proxy_track(&g));
                let r = ProxyGeometry::of_source_track(&st, (out, out))
                    .unwrap_or_else(|e| panic!("{w}x{h} -> {out}, u = {u}: {e}"));
                assert_eq!(
                    (r.crop, r.proxy_query),
                    (g.crop, g.proxy_query),
                    "{w}x{h}, u = {u}"
                );
                u += 0.05;
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 2048,
            rng_seed: proptest::test_runner::RngSeed::Fixed(13),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Every released crop is recovered from its source track.
        #[test]
        fn any_released_crop_is_recovered(
            w in 300u32..2500, h in 300u32..2500, fu in 0.0..1.0f64, fv in 0.0..1.0f64,
            out in proptest::sample::select(vec![256u32, 480, 512, 832]),
        ) {
            let q = [fu * f64::from(w) - 0.49, fv * f64::from(h) - 0.49];
            let g = ProxyGeometry::new((w, h), q, out, SourceFocal::default(),
                PrincipalPointRule::Released, None).unwrap();
            let st = g.track_in_source(&proxy_track(&g));
            let r = ProxyGeometry::of_source_track(&st, (out, out)).unwrap();
            proptest::prop_assert_eq!(r.crop, g.crop);
            proptest::prop_assert_eq!(r.proxy_query, g.proxy_query);
            proptest::prop_assert_eq!(r.proxy_camera, g.proxy_camera);
        }
    }
}
