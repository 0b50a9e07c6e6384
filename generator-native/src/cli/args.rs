//! Argument types and option groups shared by several commands.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;
use proxypose_solver::options::option_info;
use proxypose_solver::pnp::RobustLoss;
use proxypose_solver::{CameraSpec, SmoothOptions, TrackerOptions};

/// Largest pixel coordinate accepted, px: far beyond any video, small enough
/// to print.
const MAX_PIXEL: f64 = 1e6;

/// Parses `U,V` (two numbers, px).
pub fn parse_pixel(s: &str) -> Result<[f64; 2], String> {
    let (u, v) = s
        .split_once(',')
        .filter(|(_, v)| !v.contains(','))
        .ok_or_else(|| format!("expected U,V (two numbers separated by a comma), got {s:?}"))?;
    let num = |t: &str| {
        let x = t
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{t:?} is not a finite number"))?;
        if x.abs() > MAX_PIXEL {
            return Err(format!(
                "{t:?} is not a pixel coordinate (beyond ±{MAX_PIXEL:e} px)"
            ));
        }
        Ok(x)
    };
    Ok([num(u)?, num(v)?])
}

/// Parses `WxH` (two positive integers, px, at most 16384 each).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, e.g. 512x512, got {s:?}"))?;
    let dim = |t: &str| match t.trim().parse::<u32>() {
        Ok(n) if (1..=16384).contains(&n) => Ok(n),
        _ => Err(format!("{t:?} is not a size between 1 and 16384 px")),
    };
    Ok((dim(w)?, dim(h)?))
}

fn parse_f64(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| format!("{s:?} is not a number"))
}

/// A finite number ≥ 0.
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = parse_f64(s)?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite number >= 0, got {s}"))
    }
}

/// A finite number > 0.
pub fn positive(s: &str) -> Result<f64, String> {
    let v = parse_f64(s)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite number > 0, got {s}"))
    }
}

/// The `--help` text of the tracking setting `id`: the solver's option table
/// ([`proxypose_solver::option_table`]) with its default, the same text and
/// default the page's settings panel shows.
pub fn table_help(id: &str) -> String {
    option_info(id)
        .map(|o| o.help_line())
        .unwrap_or_else(|| panic!("no setting {id:?} in the solver's option table"))
}

/// A value parser for the tracking setting `id`: a number in the range the
/// solver's option table gives it.
pub fn table_value(
    id: &'static str,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v = parse_f64(s)?;
        match option_info(id) {
            Some(o) => o.check(v).map(|()| v),
            None => Ok(v),
        }
    }
}

/// Focal length of the proxy camera.
#[derive(Debug, Clone, Args)]
pub struct CameraArgs {
    // The help texts of the settings below come from the solver's option
    // table (`table_help`); the solver checks the values (`CameraSpec`), so
    // that a bad one is an error naming the input file, as in the page.
    /// Horizontal field of view, degrees.
    #[arg(
        long,
        value_name = "DEG",
        conflicts_with = "focal",
        allow_negative_numbers = true,
        help = table_help("fov_deg")
    )]
    pub fov_deg: Option<f64>,
    /// Focal length, px.
    #[arg(long, value_name = "PX", allow_negative_numbers = true, help = table_help("focal_px"))]
    pub focal: Option<f64>,
    /// Principal point, px.
    #[arg(long, value_name = "CX,CY", requires = "focal", value_parser = parse_pixel,
          allow_hyphen_values = true, help = table_help("principal_point"))]
    pub principal_point: Option<[f64; 2]>,
}

impl CameraArgs {
    /// Whether a camera was given (--fov-deg or --focal), which a depth
    /// map's intrinsics then do not replace.
    pub fn given(&self) -> bool {
        self.fov_deg.is_some() || self.focal.is_some()
    }

    /// The camera asked for (the solver's default, 45°, when neither
    /// option is given).
    pub fn spec(&self) -> CameraSpec {
        CameraSpec {
            fov_deg: self.fov_deg,
            focal_px: self.focal,
            principal_point: self.principal_point,
            cube_edge: None,
        }
    }
}

/// Settings of temporal smoothing and bundle adjustment. Help texts,
/// defaults and ranges come from the solver's option table ([`table_help`],
/// [`table_value`]), as the page's settings panel does.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Smoothing (temporal Levenberg-Marquardt)")]
pub struct SmoothArgs {
    /// `w_t`.
    #[arg(long = "w-t", value_name = "W", value_parser = table_value("w_t"), help = table_help("w_t"))]
    pub w_t: Option<f64>,
    /// `w_r`.
    #[arg(long = "w-r", value_name = "W", value_parser = table_value("w_r"), help = table_help("w_r"))]
    pub w_r: Option<f64>,
    /// `w_at`.
    #[arg(long = "w-at", value_name = "W", value_parser = table_value("w_at"), help = table_help("w_at"))]
    pub w_at: Option<f64>,
    /// `w_ar`.
    #[arg(long = "w-ar", value_name = "W", value_parser = table_value("w_ar"), help = table_help("w_ar"))]
    pub w_ar: Option<f64>,
    /// Loss on corner reprojection errors during smoothing.
    /// Default huber (with --huber-px).
    #[arg(long, value_name = "LOSS", value_enum)]
    pub smooth_loss: Option<LossKind>,
    /// Most iterations.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000),
          help = table_help("smooth_iterations"))]
    pub smooth_iterations: Option<u32>,
    /// Let frame 1's pose move too (by default it stays the canonical pose the
    /// proxy was generated from).
    #[arg(long)]
    pub free_first: bool,
    /// Step tolerance.
    #[arg(long, value_name = "TOL", value_parser = table_value("step_tolerance"),
          help = table_help("step_tolerance"))]
    pub step_tolerance: Option<f64>,
    /// Cost tolerance.
    #[arg(long, value_name = "TOL", value_parser = table_value("cost_tolerance"),
          help = table_help("cost_tolerance"))]
    pub cost_tolerance: Option<f64>,
    /// Initial damping.
    #[arg(long, value_name = "LAMBDA", value_parser = table_value("initial_damping"),
          help = table_help("initial_damping"))]
    pub initial_damping: Option<f64>,
    /// Noise floor, px.
    #[arg(long, value_name = "PX", value_parser = table_value("min_pixel_sigma"),
          help = table_help("min_pixel_sigma"))]
    pub min_pixel_sigma: Option<f64>,
    /// Clean-video corner RMS, px.
    #[arg(long, value_name = "PX", value_parser = table_value("clean_prior_reference_px"),
          help = table_help("clean_prior_reference_px"))]
    pub clean_prior_reference_px: Option<f64>,
    /// Floor of the clean-video scale.
    #[arg(long, value_name = "S", value_parser = table_value("clean_prior_min_scale"),
          help = table_help("clean_prior_min_scale"))]
    pub clean_prior_min_scale: Option<f64>,
}

/// A robust loss on reprojection errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LossKind {
    /// Plain least squares.
    L2,
    /// Quadratic up to --huber-px, linear beyond.
    Huber,
    /// Cauchy (Lorentzian) with scale --huber-px: outliers' pull fades.
    Cauchy,
}

impl SmoothArgs {
    /// `base` with the options given on the command line applied; `huber_px`
    /// is the scale of the robust loss.
    pub fn apply(&self, mut o: SmoothOptions, huber_px: Option<f64>) -> SmoothOptions {
        let scale = huber_px.unwrap_or(match o.loss {
            RobustLoss::Huber { scale_px } | RobustLoss::Cauchy { scale_px } => scale_px,
            RobustLoss::L2 => 1.5,
        });
        let kind = self.smooth_loss.unwrap_or(match o.loss {
            RobustLoss::L2 => LossKind::L2,
            RobustLoss::Huber { .. } => LossKind::Huber,
            RobustLoss::Cauchy { .. } => LossKind::Cauchy,
        });
        o.loss = match kind {
            LossKind::L2 => RobustLoss::L2,
            LossKind::Huber => RobustLoss::Huber { scale_px: scale },
            LossKind::Cauchy => RobustLoss::Cauchy { scale_px: scale },
        };
        if let Some(v) = self.w_t {
            o.w_t = v;
        }
        if let Some(v) = self.w_r {
            o.w_r = v;
        }
        if let Some(v) = self.w_at {
            o.w_at = v;
        }
        if let Some(v) = self.w_ar {
            o.w_ar = v;
        }
        if let Some(v) = self.smooth_iterations {
            o.max_iterations = v as usize;
        }
        if self.free_first {
            o.fix_first = false;
        }
        if let Some(v) = self.step_tolerance {
            o.step_tolerance = v;
        }
        if let Some(v) = self.cost_tolerance {
            o.cost_tolerance = v;
        }
        if let Some(v) = self.initial_damping {
            o.initial_damping = v;
        }
        if let Some(v) = self.min_pixel_sigma {
            o.min_pixel_sigma = v;
        }
        o
    }

    /// `o` with the noise scaling of the acceleration weights applied (the
    /// tracker options that smoothing and bundle adjustment share).
    pub fn apply_prior_scale(&self, mut o: TrackerOptions) -> TrackerOptions {
        if let Some(v) = self.clean_prior_reference_px {
            o.clean_prior_reference_px = v;
        }
        if let Some(v) = self.clean_prior_min_scale {
            o.clean_prior_min_scale = v;
        }
        o
    }
}

/// Settings of the per-frame detector and solver; help texts, defaults and
/// ranges from the solver's option table, as [`SmoothArgs`].
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Detection and per-frame solving")]
pub struct DetectArgs {
    /// Colour threshold.
    #[arg(long, value_name = "DIST", value_parser = table_value("color_threshold"),
          help = table_help("color_threshold"))]
    pub color_threshold: Option<f64>,
    /// Smallest face area.
    #[arg(long, value_name = "PX2", value_parser = table_value("min_area"),
          help = table_help("min_area"))]
    pub min_area: Option<f64>,
    /// Polygon tolerance.
    #[arg(long, value_name = "FRAC", value_parser = table_value("approx_epsilon"),
          help = table_help("approx_epsilon"))]
    pub approx_epsilon: Option<f64>,
    /// Edge window, px.
    #[arg(long, value_name = "PX", value_parser = clap::value_parser!(u32).range(1..=32),
          help = table_help("edge_window"))]
    pub edge_window: Option<u32>,
    /// Keep faces that touch the image border (their corners may be cut off).
    #[arg(long)]
    pub keep_border: bool,
    /// Drop every face that touches the image border, instead of using the
    /// corners of such a face that the border does not cut.
    #[arg(long)]
    pub no_border_corners: bool,
    /// Keep the polygon's pixel corners instead of refining them to sub-pixel.
    #[arg(long)]
    pub no_refine: bool,
    /// Transition of the Huber loss on corner errors, px, in per-frame PnP and
    /// (unless --smooth-loss l2) smoothing. Default 1.5.
    #[arg(long, value_name = "PX", value_parser = table_value("huber_px"))]
    pub huber_px: Option<f64>,
    /// Largest frame RMS, px.
    #[arg(long, value_name = "PX", value_parser = table_value("max_rms_px"),
          help = table_help("max_rms_px"))]
    pub max_rms_px: Option<f64>,
    /// Outlier face RMS, px.
    #[arg(long, value_name = "PX", value_parser = table_value("outlier_face_px"),
          help = table_help("outlier_face_px"))]
    pub outlier_face_px: Option<f64>,
    /// Do not estimate the proxy's sub-pixel registration from frame 1.
    #[arg(long)]
    pub no_register: bool,
    /// Re-match factor.
    #[arg(long, value_name = "X", value_parser = table_value("rematch_factor"),
          help = table_help("rematch_factor"))]
    pub rematch_factor: Option<f64>,
    /// Suspect rotation uncertainty, degrees.
    #[arg(long, value_name = "DEG", value_parser = table_value("suspect_rot_std_deg"),
          help = table_help("suspect_rot_std_deg"))]
    pub suspect_rot_std_deg: Option<f64>,
    /// Suspect disagreement, degrees.
    #[arg(long, value_name = "DEG", value_parser = table_value("suspect_disagreement_deg"),
          help = table_help("suspect_disagreement_deg"))]
    pub suspect_disagreement_deg: Option<f64>,
    /// Suspect tail uncertainty, degrees.
    #[arg(long, value_name = "DEG", value_parser = table_value("suspect_tail_rot_std_deg"),
          help = table_help("suspect_tail_rot_std_deg"))]
    pub suspect_tail_rot_std_deg: Option<f64>,
    /// Suspect uncertainty widened for persistent misfit, degrees.
    #[arg(long, value_name = "DEG", value_parser = table_value("suspect_persistent_rot_std_deg"),
          help = table_help("suspect_persistent_rot_std_deg"))]
    pub suspect_persistent_rot_std_deg: Option<f64>,
}

impl DetectArgs {
    /// `o` with the detector, solver and flag options applied (smoothing aside).
    pub fn apply(&self, mut o: TrackerOptions) -> TrackerOptions {
        let d = &mut o.solve.detect;
        if let Some(v) = self.color_threshold {
            d.color_threshold = v;
        }
        if let Some(v) = self.min_area {
            d.min_area = v;
        }
        if let Some(v) = self.approx_epsilon {
            d.approx_epsilon = v;
        }
        if let Some(v) = self.edge_window {
            d.edge_window = v as usize;
        }
        if self.keep_border {
            d.reject_border = false;
        }
        if self.no_border_corners {
            d.border_corners = false;
        }
        if self.no_refine {
            d.refinement = proxypose_solver::detect::CornerRefinement::None;
        }
        if let Some(v) = self.huber_px {
            o.solve.huber_px = v;
        }
        if let Some(v) = self.max_rms_px {
            o.solve.max_rms_px = v;
        }
        if let Some(v) = self.outlier_face_px {
            o.solve.outlier_face_px = v;
        }
        if self.no_register {
            o.auto_register = false;
        }
        if let Some(v) = self.rematch_factor {
            o.rematch_factor = v;
        }
        if let Some(v) = self.suspect_rot_std_deg {
            o.suspect_rot_std_deg = v;
        }
        if let Some(v) = self.suspect_tail_rot_std_deg {
            o.suspect_tail_rot_std_deg = v;
        }
        if let Some(v) = self.suspect_persistent_rot_std_deg {
            o.suspect_persistent_rot_std_deg = v;
        }
        if let Some(v) = self.suspect_disagreement_deg {
            o.suspect_disagreement_deg = v;
        }
        o
    }
}

/// Checks, before any work, that `path` can become a file: its folder exists
/// and it is not itself a folder.
pub fn check_output_file(path: &Path, what: &str) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!(
            "{}: {what} is a folder, expected a file name",
            path.display()
        );
    }
    check_parent(path, what)
}

/// Checks that the folder `path` would be created in exists and takes a new
/// file, so that a long run does not fail only when it writes its result.
pub fn check_parent(path: &Path, what: &str) -> anyhow::Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        bail!(
            "{}: cannot write the {what}: folder {} does not exist",
            path.display(),
            parent.display()
        );
    }
    // An unnamed file, gone when dropped: the only test of writability that
    // holds for root, ACLs and read-only mounts alike.
    if let Err(e) = tempfile::tempfile_in(&parent) {
        bail!(
            "{}: cannot write the {what}: folder {} does not take new files ({e})",
            path.display(),
            parent.display()
        );
    }
    Ok(())
}

/// Whether `a` and `b` name one file or folder: the same inode where both
/// exist, else the same absolute path once the existing part is resolved
/// (symlinks, `..`, `./`).
pub fn same_path(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    match (resolved(a), resolved(b)) {
        (Some(x), Some(y)) => x == y,
        _ => false,
    }
}

/// Whether `path` lies inside the existing folder `dir` (after resolving both).
pub fn is_inside(path: &Path, dir: &Path) -> bool {
    match (resolved(path), dir.canonicalize()) {
        (Some(p), Ok(d)) => d.is_dir() && p != d && p.starts_with(&d),
        _ => false,
    }
}

/// `path` made absolute with its longest existing ancestor canonicalised.
fn resolved(path: &Path) -> Option<PathBuf> {
    let abs = std::path::absolute(path).ok()?;
    let mut tail = Vec::new();
    let mut head = abs.as_path();
    loop {
        if let Ok(c) = head.canonicalize() {
            let mut out = c;
            for part in tail.iter().rev() {
                out.push(part);
            }
            return Some(out);
        }
        tail.push(head.file_name()?.to_os_string());
        head = head.parent()?;
    }
}

/// Refuses, before any work, a run whose outputs would overwrite one of its
/// inputs or each other. `inputs` and `outputs` are (path, what it is) pairs,
/// e.g. `(video, "the input video")` and `(track, "--out")`.
pub fn check_distinct(inputs: &[(&Path, &str)], outputs: &[(&Path, &str)]) -> anyhow::Result<()> {
    for (i, (out, what)) in outputs.iter().enumerate() {
        for (input, name) in inputs {
            if same_path(out, input) {
                bail!(
                    "{}: {what} would overwrite {name}; choose another output name",
                    out.display()
                );
            }
        }
        for (other, other_what) in &outputs[..i] {
            if same_path(out, other) {
                bail!(
                    "{}: given as both {other_what} and {what}; each output needs its own name",
                    out.display()
                );
            }
        }
    }
    Ok(())
}

/// Reads a file to a string, naming it in the error.
pub fn read_text(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// The number after "Default" in an option's help.
    fn help_default(command: &str, id: &str) -> f64 {
        let cli = crate::cli::Cli::command();
        let sub = cli.find_subcommand(command).unwrap();
        let arg = sub.get_arguments().find(|a| a.get_id() == id).unwrap();
        let help = arg.get_help().unwrap().to_string();
        let tail = help
            .split("Default ")
            .nth(1)
            .unwrap_or_else(|| panic!("{id}: {help}"));
        let num: String = tail
            .chars()
            .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | '-' | '+'))
            .collect();
        num.trim_end_matches('.')
            .parse()
            .unwrap_or_else(|_| panic!("{id}: {help}"))
    }

    /// Every default a --help text states is the one the code uses.
    #[test]
    fn help_states_the_defaults_in_use() {
        let t = TrackerOptions::default();
        let s = t.smooth.unwrap_or_default();
        let d = &t.solve.detect;
        let scale = match s.loss {
            RobustLoss::Huber { scale_px } | RobustLoss::Cauchy { scale_px } => scale_px,
            RobustLoss::L2 => f64::NAN,
        };
        let expected = [
            ("w_t", s.w_t),
            ("w_r", s.w_r),
            ("w_at", s.w_at),
            ("w_ar", s.w_ar),
            ("smooth_iterations", s.max_iterations as f64),
            ("step_tolerance", s.step_tolerance),
            ("cost_tolerance", s.cost_tolerance),
            ("initial_damping", s.initial_damping),
            ("min_pixel_sigma", s.min_pixel_sigma),
            ("color_threshold", d.color_threshold),
            ("min_area", d.min_area),
            ("approx_epsilon", d.approx_epsilon),
            ("edge_window", d.edge_window as f64),
            ("huber_px", t.solve.huber_px),
            ("max_rms_px", t.solve.max_rms_px),
            ("outlier_face_px", t.solve.outlier_face_px),
            ("rematch_factor", t.rematch_factor),
            ("suspect_rot_std_deg", t.suspect_rot_std_deg),
            ("suspect_disagreement_deg", t.suspect_disagreement_deg),
            ("suspect_tail_rot_std_deg", t.suspect_tail_rot_std_deg),
            (
                "suspect_persistent_rot_std_deg",
                t.suspect_persistent_rot_std_deg,
            ),
        ];
        for (id, want) in expected {
            let said = help_default("track", id);
            assert!(
                (said - want).abs() <= 1e-12 * want.abs(),
                "track --help says {id} defaults to {said}, the code uses {want}"
            );
        }
        assert_eq!(help_default("track", "huber_px"), scale);
        assert_eq!(help_default("bundle", "huber_px"), scale);
        assert_eq!(
            help_default("track", "fov_deg"),
            proxypose_solver::camera::DEFAULT_FOV_DEG
        );
    }

    /// The help of every numeric tracking setting is the solver's option
    /// table's line, the text the page's settings panel shows; and the
    /// parsers refuse what the table's range refuses.
    #[test]
    fn help_and_ranges_come_from_the_solvers_option_table() {
        use proxypose_solver::options::OptionKind;
        let cli = crate::cli::Cli::command();
        let track = cli.find_subcommand("track").unwrap();
        let mut checked = 0;
        for o in proxypose_solver::option_table() {
            // --huber-px and --query say more than the table: the first also
            // sets the smoothing loss's scale, the second the pixel's frame.
            if matches!(o.kind, OptionKind::Bool | OptionKind::Switch)
                || ["huber_px", "query"].contains(&o.id)
            {
                continue;
            }
            let id = o
                .cli
                .map(|c| c.trim_start_matches("--").replace('-', "_"))
                .unwrap_or_else(|| o.id.to_string());
            let arg = track
                .get_arguments()
                .find(|a| a.get_id() == id.as_str())
                .unwrap_or_else(|| panic!("track has no argument for {}", o.id));
            assert_eq!(
                arg.get_help().unwrap().to_string(),
                o.help_line(),
                "{}",
                o.id
            );
            if o.kind == OptionKind::Number {
                if let Some(m) = o.min {
                    let below = if o.min_exclusive { m } else { m - 1.0 };
                    assert!(table_value(o.id)(&below.to_string()).is_err(), "{}", o.id);
                }
            }
            checked += 1;
        }
        assert!(checked >= 20, "{checked}");
    }
}
