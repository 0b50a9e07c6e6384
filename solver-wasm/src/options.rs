//! The user-facing settings of a tracking run, in one table: what each is
//! called, where it sits in [`TrackSettings`], its default, unit, range and a
//! line of help. The command line's `--help` and the page's settings panel
//! are both made from it, so neither keeps its own list of defaults.
//!
//! Defaults are read from the `Default` implementations of
//! [`TrackSettings`] (and so of [`crate::TrackerOptions`],
//! [`crate::SolveOptions`], [`crate::DetectOptions`],
//! [`crate::SmoothOptions`]) when the table is built, never written twice.

use serde::Serialize;
use serde_json::Value;

use crate::camera::{DEFAULT_FOV_DEG, MAX_FOV_DEG, MIN_FOV_DEG};
use crate::refine::SmoothOptions;
use crate::session::TrackSettings;

/// What kind of value a setting takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OptionKind {
    /// A real number.
    Number,
    /// A whole number.
    Integer,
    /// `true` or `false`.
    Bool,
    /// A pixel `[u, v]` (written `U,V`), or `null`.
    Pixel,
    /// Whether a group of settings is used at all: the object at `key`, or
    /// `null` for off (e.g. `tracker.smooth`).
    Switch,
}

/// Which part of the run a setting belongs to (the panel's and `--help`'s
/// grouping).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OptionGroup {
    /// The proxy camera and the query.
    Camera,
    /// Face detection and per-frame solving.
    Detection,
    /// Temporal smoothing (and the prior of bundle adjustment).
    Smoothing,
    /// When a frame is flagged suspect.
    Flags,
}

/// One user-facing setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptionInfo {
    /// Short unique name, `snake_case`: the command line's argument id (its
    /// option is `--` and this with `-` for `_`, unless [`Self::cli`] says
    /// otherwise) and the page's form field name.
    pub id: &'static str,
    /// Dotted path of the value in a [`TrackSettings`] object, e.g.
    /// `tracker.smooth.w_at` (camera fields sit at the top: `fov_deg`).
    pub key: &'static str,
    /// The command-line option that sets it, when it is not `--id` (e.g.
    /// `--focal`, or `--no-smooth` for a switch that is on by default).
    pub cli: Option<&'static str>,
    /// Part of the run.
    pub group: OptionGroup,
    /// A label for a form, a few words.
    pub label: &'static str,
    /// Kind of value.
    pub kind: OptionKind,
    /// The value used when the setting is not given (from the `Default`
    /// implementations): a number, a bool, or `null` for "none / found
    /// automatically".
    pub default: Value,
    /// Unit of the value, e.g. `px`, `deg`, `px²`; empty for plain numbers.
    pub unit: &'static str,
    /// Smallest value accepted.
    pub min: Option<f64>,
    /// Whether `min` itself is refused (`> min` rather than `≥ min`).
    pub min_exclusive: bool,
    /// Largest value accepted.
    pub max: Option<f64>,
    /// Whether `max` itself is refused.
    pub max_exclusive: bool,
    /// One line of help (without the default, which [`Self::help_line`]
    /// adds).
    pub help: &'static str,
    /// Whether a settings panel may tuck it away behind "more".
    pub advanced: bool,
}

impl OptionInfo {
    /// The help text with the default: `"<help> Default <default>."` (or no
    /// default sentence when it is `null` or a bool), as `--help` prints it.
    pub fn help_line(&self) -> String {
        match self.default.as_f64() {
            Some(v) if !matches!(self.kind, OptionKind::Bool | OptionKind::Switch) => {
                format!("{} Default {}.", self.help, format_number(v))
            }
            _ => self.help.to_string(),
        }
    }

    /// Checks a value against the range; the message says the range and the
    /// value, e.g. `must be a finite number > 0, got -1`.
    pub fn check(&self, v: f64) -> Result<(), String> {
        let low = self
            .min
            .is_none_or(|m| if self.min_exclusive { v > m } else { v >= m });
        let high = self
            .max
            .is_none_or(|m| if self.max_exclusive { v < m } else { v <= m });
        let whole = self.kind != OptionKind::Integer || v.fract() == 0.0;
        if v.is_finite() && low && high && whole {
            return Ok(());
        }
        let what = if self.kind == OptionKind::Integer {
            "a whole number"
        } else {
            "a finite number"
        };
        let mut range = Vec::new();
        if let Some(m) = self.min {
            range.push(format!(
                "{} {}",
                if self.min_exclusive { ">" } else { ">=" },
                format_number(m)
            ));
        }
        if let Some(m) = self.max {
            range.push(format!(
                "{} {}",
                if self.max_exclusive { "<" } else { "<=" },
                format_number(m)
            ));
        }
        Err(format!(
            "must be {what} {}, got {}",
            range.join(" and "),
            format_number(v)
        ))
    }
}

/// A number as help texts write it: plain decimals (`150000`, `0.02`), and
/// exponents for tiny values (`1e-10`).
pub fn format_number(v: f64) -> String {
    if v != 0.0 && v.abs() < 1e-3 {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Builder of the table's entries.
struct Entry(OptionInfo);

impl Entry {
    fn new(
        id: &'static str,
        key: &'static str,
        group: OptionGroup,
        label: &'static str,
        kind: OptionKind,
        default: Value,
    ) -> Entry {
        Entry(OptionInfo {
            id,
            key,
            cli: None,
            group,
            label,
            kind,
            default,
            unit: "",
            min: None,
            min_exclusive: false,
            max: None,
            max_exclusive: false,
            help: "",
            advanced: false,
        })
    }
    fn unit(mut self, u: &'static str) -> Entry {
        self.0.unit = u;
        self
    }
    fn min(mut self, m: f64) -> Entry {
        self.0.min = Some(m);
        self
    }
    fn above(mut self, m: f64) -> Entry {
        self.0.min = Some(m);
        self.0.min_exclusive = true;
        self
    }
    fn max(mut self, m: f64) -> Entry {
        self.0.max = Some(m);
        self
    }
    fn below(mut self, m: f64) -> Entry {
        self.0.max = Some(m);
        self.0.max_exclusive = true;
        self
    }
    fn cli(mut self, c: &'static str) -> Entry {
        self.0.cli = Some(c);
        self
    }
    fn advanced(mut self) -> Entry {
        self.0.advanced = true;
        self
    }
    fn help(mut self, h: &'static str) -> OptionInfo {
        self.0.help = h;
        self.0
    }
}

/// Every user-facing setting of a tracking run, in the order a form shows
/// them; defaults from [`TrackSettings::default`] (camera default explicit).
pub fn option_table() -> Vec<OptionInfo> {
    use OptionGroup::{Camera, Detection, Flags, Smoothing};
    use OptionKind::{Bool, Integer, Number, Pixel, Switch};
    let d = TrackSettings::default().normalized();
    let t = d.tracker;
    let det = t.solve.detect;
    let s = t.smooth.unwrap_or_default();
    let n = |v: f64| Value::from(v);
    let fov = d.camera.fov_deg.unwrap_or(DEFAULT_FOV_DEG);
    vec![
        // ---- camera
        Entry::new("fov_deg", "fov_deg", Camera, "Field of view", Number, n(fov))
            .unit("deg")
            .min(MIN_FOV_DEG)
            .max(MAX_FOV_DEG)
            .help("Horizontal field of view of the proxy video, degrees."),
        Entry::new("focal_px", "focal_px", Camera, "Focal length", Number, Value::Null)
            .cli("--focal")
            .unit("px")
            .above(0.0)
            .help("Focal length of the proxy video, pixels (instead of the field of view)."),
        Entry::new(
            "principal_point",
            "principal_point",
            Camera,
            "Principal point",
            Pixel,
            Value::Null,
        )
        .unit("px")
        .advanced()
        .help(
            "Principal point CX,CY, pixels (with the focal length); default the frame centre. \
             A proxy cut off-centre from its source has it where the crop put the source's.",
        ),
        Entry::new("query", "query", Camera, "Query pixel", Pixel, Value::Null)
            .unit("px")
            .help(
                "The marked pixel U,V the proxy was generated for; not given, it is found in \
                 frame 1 (the corner where the visible faces meet).",
            ),
        // ---- detection and per-frame solving
        Entry::new(
            "color_threshold",
            "tracker.solve.detect.color_threshold",
            Detection,
            "Colour threshold",
            Number,
            n(det.color_threshold),
        )
        .unit("RGB levels")
        .above(0.0)
        .max(442.0)
        .help(
            "Largest Euclidean RGB distance (0-441, 8-bit levels) from a face colour for a \
             pixel to count as that face.",
        ),
        Entry::new(
            "min_area",
            "tracker.solve.detect.min_area",
            Detection,
            "Minimum face area",
            Number,
            n(det.min_area),
        )
        .unit("px²")
        .min(0.0)
        .help(
            "Smallest face quadrilateral kept, px² at 512 px image height (scaled by \
             (height/512)² for other sizes), measured on its refined corners.",
        ),
        Entry::new(
            "approx_epsilon",
            "tracker.solve.detect.approx_epsilon",
            Detection,
            "Polygon tolerance",
            Number,
            n(det.approx_epsilon),
        )
        .above(0.0)
        .below(0.5)
        .advanced()
        .help("Polygon approximation tolerance, fraction of the contour's perimeter."),
        Entry::new(
            "edge_window",
            "tracker.solve.detect.edge_window",
            Detection,
            "Edge window",
            Integer,
            Value::from(det.edge_window),
        )
        .unit("px")
        .min(1.0)
        .max(32.0)
        .advanced()
        .help(
            "Half-width of the scanline window across an edge for sub-pixel corners, px \
             (larger tolerates more blur, smaller thinner faces).",
        ),
        Entry::new(
            "reject_border",
            "tracker.solve.detect.reject_border",
            Detection,
            "Drop faces on the border",
            Bool,
            Value::Bool(det.reject_border),
        )
        .cli("--keep-border")
        .advanced()
        .help("Drop faces that touch the image border (their corners may be cut off)."),
        Entry::new(
            "border_corners",
            "tracker.solve.detect.border_corners",
            Detection,
            "Corners of border-cut faces",
            Bool,
            Value::Bool(det.border_corners),
        )
        .cli("--no-border-corners")
        .advanced()
        .help(
            "Of a face the image border cuts, use the corners the border leaves (with \
             reject_border; off: drop such faces whole).",
        ),
        Entry::new(
            "huber_px",
            "tracker.solve.huber_px",
            Detection,
            "Huber scale",
            Number,
            n(t.solve.huber_px),
        )
        .unit("px")
        .above(0.0)
        .advanced()
        .help("Transition of the Huber loss on corner errors in per-frame PnP, px."),
        Entry::new(
            "max_rms_px",
            "tracker.solve.max_rms_px",
            Detection,
            "Max frame RMS",
            Number,
            n(t.solve.max_rms_px),
        )
        .unit("px")
        .above(0.0)
        .help(
            "A frame whose reprojection RMS exceeds this is not trusted and gets the \
             constant-velocity prediction, px.",
        ),
        Entry::new(
            "outlier_face_px",
            "tracker.solve.outlier_face_px",
            Detection,
            "Outlier face RMS",
            Number,
            n(t.solve.outlier_face_px),
        )
        .unit("px")
        .above(0.0)
        .advanced()
        .help("A face whose own RMS exceeds this and 3x every other face's is dropped, px."),
        Entry::new(
            "auto_register",
            "tracker.auto_register",
            Detection,
            "Register frame 1",
            Bool,
            Value::Bool(t.auto_register),
        )
        .cli("--no-register")
        .advanced()
        .help("Estimate the proxy's sub-pixel registration from frame 1 (with a query)."),
        Entry::new(
            "rematch_factor",
            "tracker.rematch_factor",
            Detection,
            "Re-match factor",
            Number,
            n(t.rematch_factor),
        )
        .above(1.0)
        .advanced()
        .help(
            "Re-solve a frame against all face assignments when its RMS exceeds this multiple \
             of the recent median.",
        ),
        // ---- smoothing
        Entry::new(
            "smooth",
            "tracker.smooth",
            Smoothing,
            "Smoothing",
            Switch,
            Value::Bool(t.smooth.is_some()),
        )
        .cli("--no-smooth")
        .help("Temporal smoothing of the sequence (off: the per-frame poses)."),
        Entry::new("w_t", "tracker.smooth.w_t", Smoothing, "Velocity weight w_t", Number, n(s.w_t))
            .unit("px²/unit²")
            .min(0.0)
            .help(
                "Weight of the translation velocity term |t(n+1) - t(n)|², px² per scene unit² \
                 (scene unit: frame-1 depth); it pulls towards standing still, w_at does the \
                 smoothing.",
            ),
        Entry::new("w_r", "tracker.smooth.w_r", Smoothing, "Angular velocity weight w_r", Number, n(s.w_r))
            .unit("px²/rad²")
            .min(0.0)
            .help("Weight of the angular velocity term |log(R(n+1) R(n)ᵀ)|², px² per rad²."),
        Entry::new(
            "w_at",
            "tracker.smooth.w_at",
            Smoothing,
            "Acceleration weight w_at",
            Number,
            n(s.w_at),
        )
        .unit("px²/(unit/frame²)²")
        .min(0.0)
        .help(
            "Weight of the (robust) translation acceleration term |t(n+1) - 2 t(n) + t(n-1)|², \
             px² per (scene unit / frame²)².",
        ),
        Entry::new(
            "w_ar",
            "tracker.smooth.w_ar",
            Smoothing,
            "Angular acceleration weight w_ar",
            Number,
            n(s.w_ar),
        )
        .unit("px²/(rad/frame²)²")
        .min(0.0)
        .help(
            "Weight of the (robust) rotation acceleration term, the change of log(R(n+1) R(n)ᵀ) \
             from frame to frame, px² per (rad / frame²)².",
        ),
        Entry::new(
            "smooth_iterations",
            "tracker.smooth.max_iterations",
            Smoothing,
            "Iterations",
            Integer,
            Value::from(s.max_iterations),
        )
        .min(1.0)
        .max(100_000.0)
        .advanced()
        .help("Most Levenberg-Marquardt iterations of the smoothing."),
        Entry::new(
            "fix_first",
            "tracker.smooth.fix_first",
            Smoothing,
            "Hold frame 1",
            Bool,
            Value::Bool(s.fix_first),
        )
        .cli("--free-first")
        .advanced()
        .help("Hold frame 1 at the canonical pose the proxy was generated from."),
        Entry::new(
            "step_tolerance",
            "tracker.smooth.step_tolerance",
            Smoothing,
            "Step tolerance",
            Number,
            n(s.step_tolerance),
        )
        .min(0.0)
        .advanced()
        .help("Stop when every step is below this (rotation: rad; translation: fraction of |t|)."),
        Entry::new(
            "cost_tolerance",
            "tracker.smooth.cost_tolerance",
            Smoothing,
            "Cost tolerance",
            Number,
            n(s.cost_tolerance),
        )
        .min(0.0)
        .advanced()
        .help("Stop when a step lowers the cost by less than this fraction."),
        Entry::new(
            "initial_damping",
            "tracker.smooth.initial_damping",
            Smoothing,
            "Initial damping",
            Number,
            n(s.initial_damping),
        )
        .above(0.0)
        .advanced()
        .help("Initial damping, relative to the normal matrix's diagonal."),
        Entry::new(
            "min_pixel_sigma",
            "tracker.smooth.min_pixel_sigma",
            Smoothing,
            "Noise floor",
            Number,
            n(s.min_pixel_sigma),
        )
        .unit("px")
        .min(0.0)
        .advanced()
        .help("Floor on the pixel noise behind the reported uncertainties, px (1-sigma per coordinate)."),
        Entry::new(
            "clean_prior_reference_px",
            "tracker.clean_prior_reference_px",
            Smoothing,
            "Clean-video RMS",
            Number,
            n(t.clean_prior_reference_px),
        )
        .unit("px")
        .min(0.0)
        .advanced()
        .help(
            "Typical corner RMS below which both acceleration weights are scaled by \
             (RMS / this)², so that cleaner corners do not mean stiffer motion; 0 turns it off.",
        ),
        Entry::new(
            "clean_prior_min_scale",
            "tracker.clean_prior_min_scale",
            Smoothing,
            "Clean-video scale floor",
            Number,
            n(t.clean_prior_min_scale),
        )
        .min(0.0)
        .max(1.0)
        .advanced()
        .help("Smallest scale of the acceleration weights that the clean-video scaling applies."),
        // ---- suspect flags
        Entry::new(
            "suspect_rot_std_deg",
            "tracker.suspect_rot_std_deg",
            Flags,
            "Suspect rotation σ",
            Number,
            n(t.suspect_rot_std_deg),
        )
        .unit("deg")
        .above(0.0)
        .advanced()
        .help("Flag frames whose 1-sigma rotation uncertainty exceeds this, degrees."),
        Entry::new(
            "suspect_disagreement_deg",
            "tracker.suspect_disagreement_deg",
            Flags,
            "Suspect disagreement",
            Number,
            n(t.suspect_disagreement_deg),
        )
        .unit("deg")
        .above(0.0)
        .advanced()
        .help("Flag frames whose per-frame and smoothed rotations differ by more than this, degrees."),
        Entry::new(
            "suspect_tail_rot_std_deg",
            "tracker.suspect_tail_rot_std_deg",
            Flags,
            "Suspect tail σ",
            Number,
            n(t.suspect_tail_rot_std_deg),
        )
        .unit("deg")
        .above(0.0)
        .advanced()
        .help(
            "Flag the frames of a track's final run of single-face frames whose rotation \
             uncertainty exceeds this, degrees (their tilt is only extrapolated).",
        ),
        Entry::new(
            "suspect_persistent_rot_std_deg",
            "tracker.suspect_persistent_rot_std_deg",
            Flags,
            "Suspect persistent σ",
            Number,
            n(t.suspect_persistent_rot_std_deg),
        )
        .unit("deg")
        .min(0.0)
        .advanced()
        .help(
            "Flag frames whose rotation uncertainty, widened for corner misfit that persists \
             from frame to frame (a cube not quite rigid), exceeds this, degrees; 0 turns it off.",
        ),
    ]
}

/// The entry of [`option_table`] with this id.
pub fn option_info(id: &str) -> Option<OptionInfo> {
    option_table().into_iter().find(|o| o.id == id)
}

/// The default [`SmoothOptions`] the table's `tracker.smooth.*` entries
/// describe (the object a switched-on `tracker.smooth` starts from).
pub fn default_smooth() -> SmoothOptions {
    TrackSettings::default().tracker.smooth.unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::TrackSession;

    /// The value at a dotted path of a settings object; `tracker.smooth.*`
    /// of the default smoothing.
    fn at<'a>(v: &'a Value, key: &str) -> &'a Value {
        key.split('.').fold(v, |v, k| &v[k])
    }

    #[test]
    fn every_key_resolves_to_its_default() {
        let settings = serde_json::to_value(TrackSettings::default().normalized()).unwrap();
        let mut ids = std::collections::HashSet::new();
        for o in option_table() {
            assert!(ids.insert(o.id), "{} twice", o.id);
            assert!(!o.help.is_empty() && !o.label.is_empty(), "{}", o.id);
            assert!(!o.help.contains('\n'));
            let got = at(&settings, o.key);
            match o.kind {
                OptionKind::Switch => assert!(got.is_object(), "{}: {got}", o.key),
                // Unset camera fields are not written: null either way.
                _ if o.default.is_null() => assert!(got.is_null(), "{}: {got}", o.key),
                _ => assert_eq!(got, &o.default, "{}", o.key),
            }
            if let Some(v) = o.default.as_f64() {
                if o.kind != OptionKind::Switch {
                    assert_eq!(o.check(v), Ok(()), "{}: default out of range", o.id);
                }
            }
        }
        assert_eq!(
            option_info("w_at").unwrap().default,
            Value::from(default_smooth().w_at)
        );
    }

    #[test]
    fn ranges_match_what_the_solver_refuses() {
        // Values just outside a range the solver itself checks are refused
        // by the session too, so the table does not promise more.
        let refused = |key: &str, v: f64| {
            let mut s = serde_json::to_value(TrackSettings::default()).unwrap();
            let mut cur = &mut s;
            let parts: Vec<&str> = key.split('.').collect();
            for p in &parts[..parts.len() - 1] {
                cur = &mut cur[*p];
            }
            cur[parts[parts.len() - 1]] = Value::from(v);
            let st: TrackSettings = serde_json::from_value(s).unwrap();
            TrackSession::new(512, 512, &st).is_err()
        };
        for id in [
            "fov_deg",
            "color_threshold",
            "min_area",
            "approx_epsilon",
            "rematch_factor",
            "clean_prior_min_scale",
        ] {
            let o = option_info(id).unwrap();
            if let Some(m) = o.min {
                assert!(refused(o.key, m - 1e-3), "{id} below {m}");
                assert_eq!(refused(o.key, m), o.min_exclusive, "{id} at {m}");
            }
            if let Some(m) = o.max {
                assert!(refused(o.key, m + 1e-3), "{id} above {m}");
                assert_eq!(refused(o.key, m), o.max_exclusive, "{id} at {m}");
            }
        }
    }

    #[test]
    fn help_lines_and_range_messages() {
        let o = option_info("w_at").unwrap();
        assert!(
            o.help_line().ends_with("Default 150000."),
            "{}",
            o.help_line()
        );
        assert!(option_info("step_tolerance")
            .unwrap()
            .help_line()
            .ends_with("Default 1e-10."));
        assert_eq!(
            option_info("smooth").unwrap().help_line(),
            option_info("smooth").unwrap().help
        );
        let m = option_info("huber_px").unwrap().check(-1.0).unwrap_err();
        assert_eq!(m, "must be a finite number > 0, got -1");
        let m = option_info("approx_epsilon")
            .unwrap()
            .check(0.5)
            .unwrap_err();
        assert!(m.contains("< 0.5"), "{m}");
        assert!(option_info("edge_window").unwrap().check(2.5).is_err());
        assert!(option_info("w_t").unwrap().check(f64::NAN).is_err());
    }
}
