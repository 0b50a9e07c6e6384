//! `proxypose bundle`: multi-query bundle adjustment of tracks of one rigid
//! surface (paper Sec. 3.3).

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::bail;
use clap::Args;
use proxypose_solver::{
    bundle_tracks, track_json, SolveError, TrackFile, TrackResult, TrackerOptions,
};

use super::args::{positive, same_path, SmoothArgs};
use super::{load_track, Flat};
use crate::generate::points as points_file;
use crate::video::write_atomic;

/// Arguments of `proxypose bundle`.
#[derive(Debug, Clone, Args)]
pub struct BundleArgs {
    /// Tracks (proxypose.track/1 JSON, with their corners, as `proxypose track`
    /// writes them) of proxies of one rigid surface, same source video, image
    /// size and focal length (principal points may differ, as each released
    /// crop-centre proxy's does); the first sets the scale (depth scalar 1).
    ///
    /// With --points: one folder of tracks GROUP-K.json (as `track --points`
    /// and `generate --points --track` write them).
    #[arg(value_name = "TRACK.json", num_args = 1.., required = true)]
    pub inputs: Vec<PathBuf>,
    /// The released annotator's points file (points.json): the tracks of
    /// each group of two or more points are bundled, and each group's
    /// bundle track (its first point's refined track) is written to
    /// OUT/GROUP.bundle.json, the file `generate --points --track` writes.
    #[arg(long, value_name = "points.json")]
    pub points: Option<PathBuf>,
    /// With --points: redo a group whose bundle track exists.
    #[arg(long, requires = "points")]
    pub force: bool,
    /// Folder for the refined tracks, one per input under its file name
    /// (created if missing). Each has a "bundle" block with its depth scale.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Transition of the Huber loss on corner reprojection errors, px. Default 1.5.
    #[arg(long, value_name = "PX", value_parser = positive)]
    pub huber_px: Option<f64>,
    /// Smoothing settings.
    #[command(flatten)]
    pub smooth: SmoothArgs,
}

/// Output file names: each input's own, made unique when two collide.
fn output_names(inputs: &[PathBuf]) -> Vec<String> {
    let mut seen = HashSet::new();
    inputs
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let base = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("track{}.json", i + 1));
            if seen.insert(base.clone()) {
                base
            } else {
                format!("{}-{base}", i + 1)
            }
        })
        .collect()
}

/// The tracker options of the adjustment: the smoothing asked for, and the
/// prior's noise scaling.
pub fn options(a: &BundleArgs) -> TrackerOptions {
    options_of(&a.smooth, a.huber_px)
}

/// The tracker options of an adjustment with these smoothing settings and
/// Huber transition (px; `None`: the default).
pub fn options_of(smooth: &SmoothArgs, huber_px: Option<f64>) -> TrackerOptions {
    let t = smooth.apply_prior_scale(TrackerOptions::default());
    TrackerOptions {
        smooth: Some(smooth.apply(t.smooth.unwrap_or_default(), huber_px)),
        ..t
    }
}

/// A solver error of the adjustment, the track at fault named by its file.
fn explain(e: &SolveError, inputs: &[PathBuf]) -> String {
    match e {
        SolveError::Track { index, error } if *index < inputs.len() => {
            format!("{}: {}", inputs[*index].display(), error.reason())
        }
        e => format!(
            "{}: bundle adjustment failed: {}",
            inputs[0].display(),
            e.reason()
        ),
    }
}

pub(super) fn run(a: &BundleArgs) -> anyhow::Result<()> {
    if let Some(points) = &a.points {
        return run_points(a, points);
    }
    if a.inputs.len() < 2 {
        // A usage error, as clap reports one (exit code 2): clap alone cannot
        // say "two or more unless --points".
        use clap::CommandFactory;
        crate::cli::Cli::command()
            .error(
                clap::error::ErrorKind::TooFewValues,
                format!(
                    "bundle adjustment needs two or more tracks, got {} (or --points FILE and \
                     one folder of tracks)",
                    a.inputs[0].display()
                ),
            )
            .exit();
    }
    let t0 = Instant::now();
    for (i, p) in a.inputs.iter().enumerate() {
        if let Some(q) = a.inputs[..i].iter().find(|q| same_path(p, q)) {
            bail!(
                "{}: given twice (also as {}); bundle adjustment needs tracks of different proxies",
                p.display(),
                q.display()
            );
        }
    }
    let files: Vec<TrackFile> = a
        .inputs
        .iter()
        .map(|p| load_track(p))
        .collect::<anyhow::Result<_>>()?;
    // The priors' weights are per scene unit², so a track in metres would be
    // smoothed s² times too stiff or too loose; and every track's scale is
    // what the adjustment estimates.
    for (f, p) in files.iter().zip(&a.inputs) {
        if let Some(u) = &f.units {
            bail!(
                "{}: a track in {u:?} (made with a depth map); bundle adjustment takes unitless \
                 tracks: track the proxies without --depth/--da3",
                p.display()
            );
        }
    }
    if a.out.exists() && !a.out.is_dir() {
        bail!("{}: exists and is not a folder", a.out.display());
    }
    let names = output_names(&a.inputs);
    for (name, input) in names.iter().zip(&a.inputs) {
        let target = a.out.join(name);
        if let (Ok(x), Ok(y)) = (target.canonicalize(), input.canonicalize()) {
            if x == y {
                bail!(
                    "{}: would overwrite the input; choose another --out folder",
                    target.display()
                );
            }
        }
    }

    // The checks (one image size and focal length, frame counts, corners,
    // cube in front), the principal-point and registration shift, the start
    // and the noise-scaled prior are the solver's, shared with the page.
    let results: Vec<TrackResult> = files.iter().map(TrackFile::to_result).collect();
    let ba = bundle_tracks(&results, &options(a))
        .map_err(|e| anyhow::anyhow!("{}", explain(&e, &a.inputs)))?;
    let docs = ba
        .documents()
        .iter()
        .map(|d| track_json(d, None))
        .collect::<Result<Vec<_>, _>>()
        .flat()?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create the folder ({e})", a.out.display()))?;
    for (name, text) in names.iter().zip(&docs) {
        write_atomic(a.out.join(name), text.as_bytes()).flat()?;
    }

    println!(
        "bundle adjustment of {} tracks, {} frames: {} iterations, {}, cost {:.1} -> {:.1} px² \
         ({:.2} s)",
        files.len(),
        files[0].frames.len(),
        ba.iterations,
        if ba.converged {
            "converged"
        } else {
            "not converged"
        },
        ba.initial_cost,
        ba.final_cost,
        t0.elapsed().as_secs_f64()
    );
    println!("depth scalars (relative to the first track):");
    for (q, p) in a.inputs.iter().enumerate() {
        let note = if q == 0 {
            "(fixed)".to_string()
        } else {
            format!("± {:.4}", ba.scale_std[q])
        };
        println!("  {:<40} s = {:.4} {note}", p.display(), ba.scales[q]);
    }
    println!("wrote {} tracks to {}", docs.len(), a.out.display());
    Ok(())
}

/// `bundle TRACKS --points FILE --out DIR`: one bundle track per group.
fn run_points(a: &BundleArgs, file: &Path) -> anyhow::Result<()> {
    let points = points_file::load(file)?;
    let [dir] = a.inputs.as_slice() else {
        bail!(
            "{}: with --points, give one folder of tracks GROUP-K.json, not {} paths",
            file.display(),
            a.inputs.len()
        );
    };
    if !dir.is_dir() {
        bail!(
            "{}: with --points, the input is the folder of tracks GROUP-K.json",
            dir.display()
        );
    }
    super::points::check_folder(&a.out, "--out")?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| anyhow::anyhow!("{}: cannot create the folder ({e})", a.out.display()))?;
    super::points::bundle_groups(
        &points,
        (dir, &a.out),
        &options(a),
        a.force,
        &HashSet::new(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// The command's adjustment is the solver's function with the options
    /// the arguments ask for: the same tracks give the same documents.
    #[test]
    fn bundle_is_the_solvers_bundle_of_tracks() {
        let cli = crate::cli::Cli::try_parse_from([
            "proxypose",
            "bundle",
            "a.json",
            "b.json",
            "--out",
            "d",
            "--w-at",
            "2e5",
            "--clean-prior-reference-px",
            "0",
        ])
        .unwrap();
        let crate::cli::Command::Bundle(a) = cli.command else {
            panic!("not bundle")
        };
        let o = options(&a);
        assert_eq!(o.smooth.unwrap().w_at, 2e5);
        assert_eq!(o.clean_prior_reference_px, 0.0);
        let e = SolveError::InvalidInput("no corners".into()).in_track(1);
        assert_eq!(explain(&e, &a.inputs), "b.json: no corners");
    }
}
