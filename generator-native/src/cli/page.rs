//! `proxypose page`: a static results page from a folder of `generate` /
//! `track` outputs: one `index.html` of `<proxypose-viewer>` elements (each
//! showing its precomputed track, so the page loads no solver), the viewer's
//! files, and per result its track, proxy, source and a poster frame. The
//! folder is ready for any static host.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;
use proxypose_solver::points_file::PointsFile;
use proxypose_solver::{track_json, ProxyGeometry, TrackFile};

use super::args::check_parent;
use super::{load_track, Flat};
use crate::video::{open_video, while_locked, PartialGuard};

/// Arguments of `proxypose page`.
#[derive(Debug, Clone, Args)]
pub struct PageArgs {
    /// A result folder (a track JSON, its proxy video and optionally its
    /// source video, as `generate --out --track` or `track` wrote them; for a
    /// track in the proxy camera also the annotator's points.json, which
    /// gives the source pixel the proxy was cut around), or a folder of such
    /// folders (one result each, in name order).
    #[arg(value_name = "RESULTS_DIR")]
    pub results: PathBuf,
    /// The site folder to write (created; a page this command wrote before is
    /// replaced, any other non-empty folder is refused).
    #[arg(long, value_name = "SITE_DIR")]
    pub out: PathBuf,
    /// The page's title.
    #[arg(long, value_name = "TEXT", default_value = "ProxyPose results")]
    pub title: String,
    /// Captions: a JSON object from result name (its folder's name) to text.
    #[arg(long, value_name = "CAPTIONS.json")]
    pub captions: Option<PathBuf>,
    /// The built viewer (www/dist after `npm --prefix www run build`).
    /// Default: $PROXYPOSE_VIEWER, else this source tree's www/dist.
    #[arg(long, value_name = "DIR")]
    pub viewer: Option<PathBuf>,
}

/// The file in a site folder that says this command wrote it.
const MARKER: &str = ".proxypose-page";

/// The viewer's files a results page needs: the element and its drawing
/// helpers (all a reader who only watches loads), and the worker, the solver
/// and the demuxer for a reader who re-solves.
const VIEWER_FILES: &[&str] = &[
    "proxypose-viewer.js",
    "track-math.js",
    "worker.js",
    "pkg",
    "vendor",
];

/// One result folder's files.
#[derive(Debug, Clone, PartialEq)]
struct Found {
    name: String,
    track: PathBuf,
    proxy: Option<PathBuf>,
    source: Option<PathBuf>,
    /// The annotator's points file beside the track (`points.json`): the
    /// source query of a track in the proxy camera.
    points: Option<PathBuf>,
}

fn is_video(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["mp4", "webm", "m4v", "mov"].contains(&e.to_ascii_lowercase().as_str()))
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Whether `p` is a `proxypose.track/1` JSON file (a ground truth or a
/// timing file is not).
fn is_track(p: &Path) -> bool {
    p.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        && std::fs::read_to_string(p)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|v| v.get("format").and_then(|f| f.as_str()) == Some("proxypose.track/1"))
}

/// The result in `dir`, if it holds a track: `track.json` or the one track
/// file there; the proxy is the video named `proxy*` (else the only video
/// left); the source is `source*` or `video*` (else the one other video).
/// Overlay videos (`*overlay*`) are neither.
fn find_result(dir: &Path) -> anyhow::Result<Option<Found>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let tracks: Vec<&PathBuf> = files.iter().filter(|p| is_track(p)).collect();
    let track = match tracks.iter().find(|p| file_name(p) == "track.json") {
        Some(t) => (*t).clone(),
        None => match tracks.as_slice() {
            [] => return Ok(None),
            [t] => (*t).clone(),
            _ => bail!(
                "{}: {} track files and none named track.json: which one is the result's?",
                dir.display(),
                tracks.len()
            ),
        },
    };
    let videos: Vec<&PathBuf> = files
        .iter()
        .filter(|p| is_video(p) && !file_name(p).to_ascii_lowercase().contains("overlay"))
        .collect();
    let named = |prefixes: &[&str]| {
        videos
            .iter()
            .find(|p| {
                let n = file_name(p).to_ascii_lowercase();
                prefixes.iter().any(|x| n.starts_with(x))
            })
            .map(|p| (*p).clone())
    };
    let mut proxy = named(&["proxy"]);
    let mut source = named(&["source", "video"]);
    let rest: Vec<PathBuf> = videos
        .iter()
        .filter(|p| Some(**p) != proxy.as_ref() && Some(**p) != source.as_ref())
        .map(|p| (*p).clone())
        .collect();
    match (proxy.is_some(), source.is_some(), rest.as_slice()) {
        (_, _, []) => {}
        (false, _, [one]) => proxy = Some(one.clone()),
        (true, false, [one]) => source = Some(one.clone()),
        _ => bail!(
            "{}: cannot tell the proxy and the source video apart among {}: name them proxy.mp4 and source.mp4",
            dir.display(),
            videos.iter().map(|p| file_name(p)).collect::<Vec<_>>().join(", ")
        ),
    }
    let name = file_name(dir);
    let points = Some(dir.join("points.json")).filter(|p| p.is_file());
    Ok(Some(Found {
        name: if name.is_empty() {
            "result".into()
        } else {
            name
        },
        track,
        proxy,
        source,
        points,
    }))
}

/// The results under `dir`: `dir` itself when it holds one, else each of
/// its sub-folders that does, in name order.
fn find_results(dir: &Path) -> anyhow::Result<Vec<Found>> {
    if !dir.is_dir() {
        bail!("{}: not a folder", dir.display());
    }
    if let Some(r) = find_result(dir)? {
        return Ok(vec![r]);
    }
    let mut subs: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    subs.sort();
    let mut out = vec![];
    for s in subs {
        if let Some(r) = find_result(&s)? {
            out.push(r);
        }
    }
    if out.is_empty() {
        bail!(
            "{}: no result found: expected a proxypose.track/1 JSON file (with its proxy video) in it or in its sub-folders",
            dir.display()
        );
    }
    Ok(out)
}

/// Text for HTML (element content and quoted attribute values).
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A name safe as one path segment of a URL on any host.
fn slug(name: &str, taken: &[String]) -> String {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '-'
            }
        })
        .collect();
    if s.is_empty() || s.starts_with('.') {
        s = format!("r{s}");
    }
    let base = s.clone();
    let mut i = 2;
    while taken.contains(&s) {
        s = format!("{base}-{i}");
        i += 1;
    }
    s
}

/// What one result's element shows, decided from its files.
#[derive(Debug, Clone, PartialEq)]
struct Shown {
    layout: &'static str,
    fps: Option<f64>,
    /// The source's size, when it is shown.
    source_size: Option<(u32, u32)>,
    note: Option<String>,
    /// The track mapped to the source camera, with the point it was cut
    /// around, when the result's track is in the proxy camera.
    mapped: Option<(TrackFile, [f64; 2])>,
}

/// What `decide` reads of a video: its frame rate, size and first frame.
struct Probe {
    fps: Option<f64>,
    size: (u32, u32),
    first: Option<image::RgbImage>,
}

fn probe(p: &Path) -> anyhow::Result<Probe> {
    let mut v = open_video(p).flat()?;
    let (fps, size) = (v.info().fps, (v.info().width, v.info().height));
    let first = v
        .next_frame()
        .flat()?
        .and_then(|f| image::RgbImage::from_raw(f.width, f.height, f.data));
    Ok(Probe { fps, size, first })
}

/// The point of `points.json` a result's proxy was generated from: the
/// file's only point, else the one named by the track's file name
/// (`GROUP-K.json`, as `generate --points --track` names them).
fn source_query(points: &Path, track: &Path) -> anyhow::Result<[f64; 2]> {
    let text = super::args::read_text(points)?;
    let file = PointsFile::parse(&text)
        .map_err(|e| anyhow::anyhow!("{}: {}", points.display(), e.reason()))?;
    let all = file.points();
    if let [(_, q)] = all.as_slice() {
        return Ok(*q);
    }
    let stem = track
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    all.iter()
        .find(|(n, _)| *n == stem)
        .map(|(_, q)| *q)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{}: {} points and none named {stem} (GROUP-K, the track's file name)",
                points.display(),
                all.len()
            )
        })
}

/// The layout: source and proxy side by side when the track is in the
/// source's camera (as `generate --track` writes it), or is in the proxy
/// camera and a `points.json` beside it gives the source pixel the proxy was
/// cut around (the track is then mapped to the source camera by the solver,
/// so the page still loads no solver); the proxy alone when there is no
/// source or the page would not know where to draw the track on it.
fn decide(r: &Found, tf: &TrackFile) -> anyhow::Result<(Shown, Option<image::RgbImage>)> {
    let k = &tf.intrinsics;
    let proxy = r.proxy.as_deref().map(probe).transpose()?;
    let source = r.source.as_deref().map(probe).transpose()?;
    let fps = proxy
        .as_ref()
        .and_then(|p| p.fps)
        .or(source.as_ref().and_then(|s| s.fps));
    // The poster is the first frame of the video the element leads with.
    let proxy_only = |note: Option<String>, proxy: Option<Probe>| {
        let shown = Shown {
            layout: "proxy",
            fps,
            source_size: None,
            note,
            mapped: None,
        };
        (shown, proxy.and_then(|p| p.first))
    };
    let (Some(s), Some(sp)) = (&r.source, source) else {
        return Ok(proxy_only(None, proxy));
    };
    let (w, h) = sp.size;
    let mut mapped = None;
    if (w, h) != (k.width, k.height) {
        let why = match &r.points {
            None => "proxypose generate --track writes tracks in the source's camera; for a track \
                     in the proxy camera put the annotator's points.json with its point beside it"
                .to_string(),
            Some(points) => {
                match source_query(points, &r.track).and_then(|q| {
                    let g = ProxyGeometry::of_proxy_track(tf, (w, h), q)
                        .map_err(|e| anyhow::anyhow!("{}: {}", points.display(), e.reason()))?;
                    Ok((g.track_in_source(tf), q))
                }) {
                    Ok(m) => {
                        mapped = Some(m);
                        String::new()
                    }
                    Err(e) => format!("{e:#}"),
                }
            }
        };
        if mapped.is_none() {
            let note = format!(
                "{}: the track is in a {}x{} camera, the source {} is {w}x{h}: showing the proxy only ({why})",
                r.name,
                k.width,
                k.height,
                file_name(s)
            );
            return Ok(proxy_only(Some(note), proxy));
        }
    }
    let layout = if r.proxy.is_some() { "both" } else { "source" };
    let shown = Shown {
        layout,
        fps,
        source_size: Some((w, h)),
        note: None,
        mapped,
    };
    Ok((shown, sp.first))
}

/// The viewer folder: `--viewer`, else $PROXYPOSE_VIEWER, else this source
/// tree's built site.
fn viewer_dir(a: &PageArgs) -> anyhow::Result<PathBuf> {
    let dir = a
        .viewer
        .clone()
        .or_else(|| std::env::var_os("PROXYPOSE_VIEWER").map(PathBuf::from))
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../www/dist"));
    if !dir.join("proxypose-viewer.js").is_file() {
        bail!(
            "{}: no built viewer there (proxypose-viewer.js): build it with `npm --prefix www ci && npm --prefix www run build`, or pass --viewer DIR",
            dir.display()
        );
    }
    Ok(dir.canonicalize().unwrap_or(dir))
}

fn copy_tree(from: &Path, to: &Path) -> anyhow::Result<()> {
    if from.is_dir() {
        std::fs::create_dir_all(to).with_context(|| format!("{}: cannot create", to.display()))?;
        for e in
            std::fs::read_dir(from).with_context(|| format!("{}: cannot read", from.display()))?
        {
            let e = e?;
            copy_tree(&e.path(), &to.join(e.file_name()))?;
        }
    } else {
        if let Some(dir) = to.parent() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
        }
        std::fs::copy(from, to)
            .with_context(|| format!("{}: cannot copy to {}", from.display(), to.display()))?;
    }
    Ok(())
}

/// One result's `<figure>`; `dir` is its folder in the site.
fn figure(r: &Found, dir: &str, shown: &Shown, has_poster: bool, caption: &str) -> String {
    let mut attrs = vec![format!("track=\"{dir}/{}\"", escape(&file_name(&r.track)))];
    if let Some(p) = &r.proxy {
        attrs.push(format!("src=\"{dir}/{}\"", escape(&file_name(p))));
    }
    if let (Some(s), Some((w, h))) = (&r.source, shown.source_size) {
        attrs.push(format!("source=\"{dir}/{}\"", escape(&file_name(s))));
        attrs.push(format!("aspect=\"{w}:{h}\""));
    }
    attrs.push(format!("layout=\"{}\"", shown.layout));
    if let Some(f) = shown.fps {
        attrs.push(format!("fps=\"{f}\""));
    }
    if has_poster {
        attrs.push(format!("poster=\"{dir}/poster.jpg\""));
    }
    attrs.push("autoplay muted loop".into());
    // Side by side panels take the width of two single ones.
    let class = if shown.layout == "both" {
        " class=\"wide\""
    } else {
        ""
    };
    format!(
        "<figure{class}>\n  <proxypose-viewer {}></proxypose-viewer>\n  <figcaption>{}</figcaption>\n</figure>\n",
        attrs.join(" "),
        escape(caption)
    )
}

fn page_html(title: &str, figures: &str) -> String {
    format!(
        r#"<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>{t}</title>
<script type="module" src="viewer/proxypose-viewer.js"></script>
<style>
body {{ max-width: 1200px; margin: 0 auto; padding: 16px; font: 15px/1.45 system-ui, sans-serif; }}
.results {{ display: grid; grid-template-columns: repeat(auto-fill, minmax(340px, 1fr)); gap: 24px; }}
figure {{ margin: 0; }}
figure.wide {{ grid-column: span 2; }}
@media (max-width: 760px) {{ figure.wide {{ grid-column: auto; }} }}
figcaption {{ margin-top: 6px; }}
</style>
</head>
<body>
<h1>{t}</h1>
<p>Each result shows its precomputed 6-DoF track; <em>Re-solve in this browser</em> tracks the proxy video again here, with nothing uploaded.</p>
<main class="results">
{figures}</main>
<footer>Written by <code>proxypose page</code> ({v}).</footer>
</body>
</html>
"#,
        t = escape(title),
        v = env!("CARGO_PKG_VERSION"),
    )
}

pub(super) fn run(a: &PageArgs) -> anyhow::Result<()> {
    let results = find_results(&a.results)?;
    let viewer = viewer_dir(a)?;
    let captions: serde_json::Map<String, serde_json::Value> = match &a.captions {
        Some(p) => {
            let text = super::args::read_text(p)?;
            match serde_json::from_str(&text) {
                Ok(serde_json::Value::Object(m)) => m,
                _ => bail!(
                    "{}: expected a JSON object of result name to caption text",
                    p.display()
                ),
            }
        }
        None => Default::default(),
    };
    for (k, v) in &captions {
        if !v.is_string() {
            bail!(
                "{}: the caption of {k:?} is not a string",
                a.captions.as_ref().unwrap().display()
            );
        }
    }
    check_parent(&a.out, "site folder")?;
    if a.out.exists() {
        let empty = a.out.is_dir() && std::fs::read_dir(&a.out)?.next().is_none();
        if !empty && !a.out.join(MARKER).is_file() {
            bail!(
                "{}: exists and is not a page written by proxypose page: remove it or choose another --out",
                a.out.display()
            );
        }
    }

    // Everything is written into a temporary folder beside the site and
    // renamed into place once complete.
    let parent = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let (tmp, _partial) = PartialGuard::create(
        || {
            tempfile::Builder::new()
                .prefix(".proxypose-page-")
                .tempdir_in(&parent)
        },
        |t| t.path().to_path_buf(),
    )
    .with_context(|| format!("{}: cannot create a temporary folder", parent.display()))?;
    let site = tmp.path();
    // Files appear in the temporary site with the interrupt handler held
    // off, so that it never removes the folder while one is being made.
    let copy_tree = |from: &Path, to: &Path| while_locked(|| copy_tree(from, to));
    for f in VIEWER_FILES {
        let from = viewer.join(f);
        if !from.exists() {
            bail!(
                "{}: the viewer lacks {f}: rebuild it (npm --prefix www run build)",
                viewer.display()
            );
        }
        copy_tree(&from, &site.join("viewer").join(f))?;
    }
    let mut figures = String::new();
    let mut taken = vec![];
    for r in &results {
        let tf = load_track(&r.track)?;
        let (shown, poster) = decide(r, &tf)?;
        if let Some(n) = &shown.note {
            eprintln!("proxypose: warning: {n}");
        }
        let slug = slug(&r.name, &taken);
        taken.push(slug.clone());
        let dir = site.join("results").join(&slug);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        // A track mapped to the source camera is written in place of the
        // result's, as `generate --track` would have written it.
        if let Some((mapped, _)) = &shown.mapped {
            let json = track_json(mapped, None).flat()?;
            while_locked(|| std::fs::write(dir.join(file_name(&r.track)), json.as_bytes()))
                .with_context(|| format!("{}: cannot write the track", dir.display()))?;
        }
        for f in [
            Some(&r.track).filter(|_| shown.mapped.is_none()),
            r.proxy.as_ref(),
            r.source.as_ref().filter(|_| shown.source_size.is_some()),
        ]
        .into_iter()
        .flatten()
        {
            copy_tree(f, &dir.join(file_name(f)))?;
        }
        if let Some(img) = &poster {
            while_locked(|| img.save_with_format(dir.join("poster.jpg"), image::ImageFormat::Jpeg))
                .with_context(|| format!("{}: cannot write the poster frame", dir.display()))?;
        }
        let caption = captions
            .get(&r.name)
            .and_then(|v| v.as_str())
            .map(str::to_string)
            .unwrap_or_else(|| r.name.clone());
        figures.push_str(&figure(
            r,
            &format!("results/{slug}"),
            &shown,
            poster.is_some(),
            &caption,
        ));
        println!(
            "  {}: {} frames, layout {}{}{}",
            r.name,
            tf.frames.len(),
            shown.layout,
            r.source
                .as_ref()
                .filter(|_| shown.source_size.is_some())
                .map(|s| format!(", source {}", file_name(s)))
                .unwrap_or_default(),
            shown
                .mapped
                .as_ref()
                .map(|(_, q)| format!(
                    " (the proxy-camera track mapped to the source camera around ({}, {}) of points.json)",
                    q[0], q[1]
                ))
                .unwrap_or_default()
        );
    }
    while_locked(|| std::fs::write(site.join("index.html"), page_html(&a.title, &figures)))
        .with_context(|| format!("{}: cannot write index.html", site.display()))?;
    while_locked(|| std::fs::write(site.join(MARKER), "written by proxypose page\n"))?;
    if a.out.exists() {
        std::fs::remove_dir_all(&a.out)
            .with_context(|| format!("{}: cannot replace it", a.out.display()))?;
    }
    let kept = tmp.keep();
    std::fs::rename(&kept, &a.out).with_context(|| {
        format!(
            "{}: cannot rename the finished site into place",
            a.out.display()
        )
    })?;
    println!(
        "wrote {} ({} results): serve it with any static file server",
        a.out.join("index.html").display(),
        results.len()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(p: &Path, text: &str) {
        std::fs::write(p, text).unwrap();
    }

    const TRACK: &str = r#"{"format": "proxypose.track/1"}"#;

    #[test]
    fn finds_one_result_or_a_folder_of_them() {
        let d = tempfile::tempdir().unwrap();
        let one = d.path().join("cup");
        std::fs::create_dir(&one).unwrap();
        touch(&one.join("track.json"), TRACK);
        touch(&one.join("gt.json"), r#"{"frames": []}"#);
        touch(&one.join("proxy.mp4"), "");
        touch(&one.join("overlay.mp4"), "");
        touch(&one.join("clip.mp4"), "");
        let r = find_result(&one).unwrap().unwrap();
        assert_eq!(r.track, one.join("track.json"));
        assert_eq!(r.proxy, Some(one.join("proxy.mp4")));
        assert_eq!(r.source, Some(one.join("clip.mp4")));
        let two = d.path().join("box");
        std::fs::create_dir(&two).unwrap();
        touch(&two.join("b.json"), TRACK);
        touch(&two.join("b.mp4"), "");
        let all = find_results(d.path()).unwrap();
        assert_eq!(
            all.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(),
            ["box", "cup"]
        );
        assert_eq!(all[0].proxy, Some(two.join("b.mp4")));
        assert_eq!(all[0].source, None);
        assert_eq!(find_results(&one).unwrap().len(), 1);
    }

    #[test]
    fn ambiguous_or_empty_folders_are_refused_with_a_reason() {
        let d = tempfile::tempdir().unwrap();
        let e = find_results(d.path()).unwrap_err().to_string();
        assert!(e.contains("no result found"), "{e}");
        touch(&d.path().join("a.json"), TRACK);
        touch(&d.path().join("b.json"), TRACK);
        let e = find_results(d.path()).unwrap_err().to_string();
        assert!(e.contains("none named track.json"), "{e}");
        touch(&d.path().join("track.json"), TRACK);
        for v in ["x.mp4", "y.mp4", "z.mp4"] {
            touch(&d.path().join(v), "");
        }
        let e = find_results(d.path()).unwrap_err().to_string();
        assert!(e.contains("name them proxy.mp4 and source.mp4"), "{e}");
    }

    /// The source query of a proxy-camera track: points.json's only point,
    /// else the one its file name names; otherwise a reason.
    #[test]
    fn the_source_query_comes_from_points_json() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("points.json");
        touch(&p, r#"{"frame_index": 0, "groups": {"g": [[10, 20]]}}"#);
        let q = source_query(&p, &d.path().join("track.json")).unwrap();
        assert_eq!(q, [10.0, 20.0]);
        touch(
            &p,
            r#"{"frame_index": 0, "groups": {"g": [[10, 20], [30, 40]], "h": [[5, 6]]}}"#,
        );
        let q = source_query(&p, &d.path().join("g-1.json")).unwrap();
        assert_eq!(q, [30.0, 40.0]);
        let e = source_query(&p, &d.path().join("track.json")).unwrap_err();
        assert!(
            e.to_string().contains("3 points and none named track"),
            "{e}"
        );
        touch(&p, r#"{"groups": 3}"#);
        assert!(source_query(&p, &d.path().join("track.json")).is_err());
    }

    #[test]
    fn html_is_escaped_and_names_are_url_safe() {
        assert_eq!(escape(r#"a<b>&"c""#), "a&lt;b&gt;&amp;&quot;c&quot;");
        let taken = vec!["cup-1".to_string()];
        assert_eq!(slug("cup 1", &taken), "cup-1-2");
        assert_eq!(slug(".hidden", &[]), "r.hidden");
        let r = Found {
            name: "x".into(),
            track: "t/track.json".into(),
            proxy: Some("t/proxy.mp4".into()),
            source: Some("t/source.mp4".into()),
            points: None,
        };
        let shown = Shown {
            layout: "both",
            fps: Some(24.0),
            source_size: Some((640, 360)),
            note: None,
            mapped: None,
        };
        let f = figure(&r, "results/x", &shown, true, "<b>cup</b>");
        assert!(f.contains(r#"track="results/x/track.json" src="results/x/proxy.mp4" source="results/x/source.mp4" aspect="640:360" layout="both" fps="24" poster="results/x/poster.jpg" autoplay muted loop"#), "{f}");
        assert!(f.contains("&lt;b&gt;cup&lt;/b&gt;"));
    }
}
