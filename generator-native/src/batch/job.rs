//! The jobs file: one JSON object a line, each one `proxypose generate` or
//! `proxypose track` run.
//!
//! A job's keys are the command's options (`fov_deg` or `fov-deg` for
//! `--fov-deg`; numbers and strings as values, `[u, v]` for a pixel, `true`
//! for a switch), turned into command-line words and parsed by the command's
//! own clap definition, so that a job is checked exactly as the command line
//! is, with the same messages. The outputs are not the job's to name: batch
//! puts them in the job's folder (`DIR/ID/`), and an output option is
//! `true` to ask for it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Result};
use clap::{CommandFactory, Parser};
use serde_json::{Map, Value};

use crate::cli::{GenerateArgs, TrackArgs};

/// `proxypose generate`'s options as a parser of their own.
#[derive(Debug, Parser)]
#[command(name = "generate")]
struct GenerateJob {
    #[command(flatten)]
    args: GenerateArgs,
}

/// `proxypose track`'s options as a parser of their own.
#[derive(Debug, Parser)]
#[command(name = "track")]
struct TrackJob {
    #[command(flatten)]
    args: TrackArgs,
}

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobKind {
    /// `generate VIDEO --query U,V`: one proxy.
    Query,
    /// `generate VIDEO --points FILE`: one proxy per annotated point.
    Points,
    /// `track PROXY`: re-solve an existing proxy video, no model.
    Proxy,
}

impl JobKind {
    /// The key holding the command's positional argument.
    fn input_key(self) -> &'static str {
        match self {
            JobKind::Proxy => "proxy",
            _ => "video",
        }
    }

    /// The outputs a job may ask for (`key: true`), with their names in the
    /// job's folder; the first is always written (its key may not be given).
    pub fn outputs(self) -> &'static [(&'static str, &'static str)] {
        match self {
            JobKind::Query => &[
                ("out", "proxy.mp4"),
                ("track", "track.json"),
                ("vis", "overlay.mp4"),
                ("save-inputs", "inputs"),
            ],
            JobKind::Points => &[
                ("out", "proxies"),
                ("track", "tracks"),
                ("vis", "overlays"),
                ("save-inputs", "inputs"),
            ],
            JobKind::Proxy => &[
                ("out", "track.json"),
                ("csv", "track.csv"),
                ("tum", "track.tum"),
                ("vis", "overlay.mp4"),
                ("timing", "timing.json"),
            ],
        }
    }

    fn command(self) -> clap::Command {
        match self {
            JobKind::Proxy => TrackJob::command(),
            _ => GenerateJob::command(),
        }
    }
}

/// Keys naming input files, resolved against the jobs file's folder when
/// relative (a Slurm task's working folder is wherever it was submitted).
const PATH_KEYS: &[&str] = &[
    "video", "proxy", "points", "models", "da3", "ort-lib", "source",
];

/// One job of a jobs file.
#[derive(Debug, Clone)]
pub struct Job {
    /// Its id: the name of its output folder.
    pub id: String,
    /// Its place among the file's jobs, 0-based (what shards divide).
    pub index: usize,
    /// Its line in the file, 1-based.
    pub line: usize,
    /// What it does.
    pub kind: JobKind,
    /// The command's words, outputs excepted.
    words: Vec<String>,
    /// The outputs asked for: option and name in the job's folder.
    outputs: Vec<(&'static str, &'static str)>,
}

/// A job's parsed command line.
#[derive(Debug, Clone)]
pub enum JobArgs {
    /// `proxypose generate`.
    Generate(Box<GenerateArgs>),
    /// `proxypose track`.
    Track(Box<TrackArgs>),
}

/// What a batch adds to the generate jobs that do not say: `--models` and
/// `--device` of `proxypose batch`.
#[derive(Debug, Clone, Default)]
pub struct Defaults {
    /// The model folder.
    pub models: Option<PathBuf>,
    /// `cpu` or `cuda`.
    pub device: Option<String>,
}

impl Job {
    /// The job's command line with its outputs in `folder`, parsed by the
    /// command's clap definition; the error is clap's message as one line.
    pub fn args_in(&self, folder: &Path) -> std::result::Result<JobArgs, String> {
        let mut words = vec![match self.kind {
            JobKind::Proxy => "track".to_string(),
            _ => "generate".to_string(),
        }];
        words.extend(self.words.iter().cloned());
        for (opt, name) in &self.outputs {
            words.push(format!("--{opt}={}", folder.join(name).display()));
        }
        // Clap's message up to its first blank line (the usage follows),
        // as one line.
        let first_line = |e: clap::Error| {
            let text = e.to_string();
            let message: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.is_empty())
                .collect();
            let line = message.join(" ");
            line.strip_prefix("error: ").unwrap_or(&line).to_string()
        };
        Ok(match self.kind {
            JobKind::Proxy => JobArgs::Track(Box::new(
                TrackJob::try_parse_from(words).map_err(first_line)?.args,
            )),
            _ => JobArgs::Generate(Box::new(
                GenerateJob::try_parse_from(words).map_err(first_line)?.args,
            )),
        })
    }

    /// The files and folders of a complete job, relative to its folder.
    pub fn output_names(&self) -> Vec<&'static str> {
        self.outputs.iter().map(|(_, n)| *n).collect()
    }
}

/// Whether `id` can name a folder: letters, digits, `_`, `-`, `.`, not
/// starting with `.` (hidden names are batch's own: partial folders), at most
/// 200 characters, and not `status` (the status folder).
fn check_id(id: &str) -> std::result::Result<(), String> {
    let safe = !id.is_empty()
        && id.len() <= 200
        && !id.starts_with('.')
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c));
    if !safe {
        return Err(format!(
            "id {id:?}: use letters, digits, '_', '-' and '.', not first (it names the job's \
             folder)"
        ));
    }
    if id == "status" {
        return Err("id \"status\" is the status folder's name; choose another".into());
    }
    Ok(())
}

/// Reads and checks a jobs file: every line a JSON object with a unique
/// `id` and the options of its command, checked by that command's parser,
/// before any job runs (so that a typo in line 90 does not stop a cluster
/// run after 89 jobs). Blank lines are skipped. Errors name the file and the
/// line.
pub fn load(path: &Path, defaults: &Defaults) -> Result<Vec<Job>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow!("{}: cannot read the jobs file ({e})", path.display()))?;
    let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let mut jobs: Vec<Job> = vec![];
    let mut seen: HashMap<String, usize> = HashMap::new();
    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        if line.trim().is_empty() {
            continue;
        }
        let at = |msg: String| anyhow!("{}:{line_no}: {msg}", path.display());
        let value: Value =
            serde_json::from_str(line).map_err(|e| at(format!("not a JSON object ({e})")))?;
        let Value::Object(map) = value else {
            return Err(at("not a JSON object ({\"id\": ..., ...})".into()));
        };
        let id = match map.get("id") {
            Some(Value::String(s)) => s.clone(),
            Some(v) => return Err(at(format!("\"id\" must be a string, got {v}"))),
            None => return Err(at("no \"id\" (the name of the job's folder)".into())),
        };
        check_id(&id).map_err(at)?;
        if let Some(first) = seen.get(&id) {
            return Err(at(format!("id {id:?} is also the id of line {first}")));
        }
        let job = parse_job(&map, &id, jobs.len(), line_no, &base, defaults)
            .map_err(|e| at(format!("job {id:?}: {e}")))?;
        seen.insert(id, line_no);
        jobs.push(job);
    }
    if jobs.is_empty() {
        bail!("{}: no jobs (one JSON object a line)", path.display());
    }
    Ok(jobs)
}

/// The ids of a jobs file, in order (for `--status`: which jobs exist),
/// with the checks of [`load`] on each line's id only, so that a file whose
/// jobs lean on `proxypose batch --models` still reads.
pub fn read_ids(path: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow!("{}: cannot read the jobs file ({e})", path.display()))?;
    let mut ids = vec![];
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let at = |msg: String| anyhow!("{}:{}: {msg}", path.display(), n + 1);
        let value: Value =
            serde_json::from_str(line).map_err(|e| at(format!("not a JSON object ({e})")))?;
        match value.get("id") {
            Some(Value::String(s)) => {
                check_id(s).map_err(at)?;
                ids.push(s.clone());
            }
            _ => return Err(at("no \"id\" string".into())),
        }
    }
    Ok(ids)
}

/// One line's job, checked by its command's parser (outputs in `DIR/ID`).
fn parse_job(
    map: &Map<String, Value>,
    id: &str,
    index: usize,
    line: usize,
    base: &Path,
    defaults: &Defaults,
) -> std::result::Result<Job, String> {
    let kind = if map.contains_key("proxy") {
        JobKind::Proxy
    } else if map.contains_key("points") {
        JobKind::Points
    } else {
        JobKind::Query
    };
    let cmd = kind.command();
    let input_key = kind.input_key();
    let input = match map.get(input_key) {
        Some(Value::String(s)) if !s.is_empty() => resolve(base, s),
        Some(v) => return Err(format!("\"{input_key}\" must be a path, got {v}")),
        None => {
            return Err(
                "give \"video\" (with \"query\" or \"points\") to generate, or \"proxy\" to \
                 re-solve a proxy video"
                    .into(),
            )
        }
    };
    let mut words = vec![input];
    let mut outputs = vec![kind.outputs()[0]];
    let mut given = vec![];
    for (key, value) in map {
        if key == "id" || key == input_key {
            continue;
        }
        if kind == JobKind::Proxy && key == "video" {
            return Err(
                "a \"proxy\" job tracks the proxy video; give its source video as \"source\" \
                 (with \"vis\": true)"
                    .into(),
            );
        }
        let long = key.replace('_', "-");
        given.push(long.clone());
        if long == "force" {
            return Err("\"force\" is an option of proxypose batch (--force), not of a job".into());
        }
        if let Some((opt, name)) = kind.outputs().iter().find(|(o, _)| *o == long) {
            if *opt == kind.outputs()[0].0 {
                return Err(format!(
                    "\"{key}\" is set by batch: this job writes DIR/{id}/{name}"
                ));
            }
            match value {
                Value::Bool(true) => outputs.push((opt, name)),
                Value::Bool(false) | Value::Null => {}
                v => {
                    return Err(format!(
                        "\"{key}\": give true to write DIR/{id}/{name} (batch names the \
                         outputs), got {v}"
                    ))
                }
            }
            continue;
        }
        let Some(arg) = cmd
            .get_arguments()
            .find(|a| a.get_long() == Some(long.as_str()))
        else {
            return Err(format!(
                "unknown key \"{key}\": not an option of proxypose {} (see its --help)",
                cmd.get_name()
            ));
        };
        let switch = !arg.get_action().takes_values();
        let text = match value {
            Value::Null => continue,
            Value::Bool(b) if switch => {
                if *b {
                    words.push(format!("--{long}"));
                }
                continue;
            }
            Value::Bool(_) => return Err(format!("\"{key}\" takes a value, not true or false")),
            _ if switch => return Err(format!("\"{key}\" is a switch: give true or false")),
            Value::String(s) => s.clone(),
            Value::Number(n) => n.to_string(),
            Value::Array(a) if !a.is_empty() && a.iter().all(Value::is_number) => {
                a.iter().map(Value::to_string).collect::<Vec<_>>().join(",")
            }
            v => {
                return Err(format!(
                    "\"{key}\": give a string, a number, true/false or a list of numbers, got {v}"
                ))
            }
        };
        let text = if PATH_KEYS.contains(&long.as_str()) {
            resolve(base, &text)
        } else {
            text
        };
        // `--key=value`: a value starting with '-' stays a value.
        words.push(format!("--{long}={text}"));
    }
    if kind != JobKind::Proxy {
        if let (Some(m), false) = (&defaults.models, given.iter().any(|k| k == "models")) {
            words.push(format!("--models={}", m.display()));
        }
        if let (Some(d), false) = (&defaults.device, given.iter().any(|k| k == "device")) {
            words.push(format!("--device={d}"));
        }
    }
    let job = Job {
        id: id.to_string(),
        index,
        line,
        kind,
        words,
        outputs,
    };
    if let JobArgs::Generate(g) = job.args_in(&Path::new("DIR").join(id))? {
        if g.steps == Some(0) {
            return Err(
                "\"steps\": 0 only prepares the model's inputs; a batch job makes a proxy \
                 (use proxypose generate --steps 0 --save-inputs DIR)"
                    .into(),
            );
        }
    }
    Ok(job)
}

/// `p` against `base` unless absolute.
fn resolve(base: &Path, p: &str) -> String {
    let path = Path::new(p);
    if path.is_absolute() || base.as_os_str().is_empty() {
        p.to_string()
    } else {
        base.join(path).display().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jobs_file(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("jobs.jsonl");
        std::fs::write(&p, text).unwrap();
        (dir, p)
    }

    fn load_err(text: &str) -> String {
        let (_d, p) = jobs_file(text);
        format!("{:#}", load(&p, &Defaults::default()).unwrap_err())
    }

    #[test]
    fn a_job_is_parsed_as_its_command_line() {
        let (dir, p) = jobs_file(concat!(
            r#"{"id": "a", "video": "v.mp4", "query": [-3, 20.5], "models": "/m", "steps": 2, "pad_short": true, "track": true}"#,
            "\n\n",
            r#"{"id": "b", "video": "/abs/v.mp4", "points": "pts.json", "models": "m", "fov-deg": 50, "vis": false}"#,
            "\n",
            r#"{"id": "c", "proxy": "p.mp4", "query": "300,200", "csv": true, "no_smooth": true, "focal": 600, "principal_point": [250.5, -3]}"#,
            "\n"
        ));
        let jobs = load(&p, &Defaults::default()).unwrap();
        assert_eq!(jobs.len(), 3);
        assert_eq!(
            jobs.iter().map(|j| (j.index, j.line)).collect::<Vec<_>>(),
            [(0, 1), (1, 3), (2, 4)]
        );
        let folder = Path::new("/out/a");
        let JobArgs::Generate(a) = jobs[0].args_in(folder).unwrap() else {
            panic!("not generate")
        };
        assert_eq!(a.video, dir.path().join("v.mp4"));
        assert_eq!(a.query, Some([-3.0, 20.5]));
        assert_eq!(a.steps, Some(2));
        assert!(a.pad_short);
        assert_eq!(a.out.as_deref(), Some(folder.join("proxy.mp4").as_path()));
        assert_eq!(
            a.track.as_deref(),
            Some(folder.join("track.json").as_path())
        );
        assert!(a.vis.is_none());
        assert_eq!(jobs[0].output_names(), ["proxy.mp4", "track.json"]);
        let JobArgs::Generate(b) = jobs[1].args_in(folder).unwrap() else {
            panic!("not generate")
        };
        assert_eq!(b.points, Some(dir.path().join("pts.json")));
        assert_eq!(b.models, dir.path().join("m"));
        assert_eq!(b.video, Path::new("/abs/v.mp4"));
        assert_eq!(b.fov_deg, Some(50.0));
        assert_eq!(b.out.as_deref(), Some(folder.join("proxies").as_path()));
        let JobArgs::Track(c) = jobs[2].args_in(folder).unwrap() else {
            panic!("not track")
        };
        assert_eq!(c.input, dir.path().join("p.mp4"));
        assert_eq!(c.query, Some([300.0, 200.0]));
        assert!(c.no_smooth);
        assert_eq!(c.camera.focal, Some(600.0));
        assert_eq!(c.camera.principal_point, Some([250.5, -3.0]));
        assert_eq!(c.out, folder.join("track.json"));
        assert_eq!(c.csv.as_deref(), Some(folder.join("track.csv").as_path()));
    }

    #[test]
    fn batch_defaults_fill_what_a_job_does_not_say() {
        let (_d, p) = jobs_file(concat!(
            r#"{"id": "a", "video": "v.mp4", "query": [3, 2]}"#,
            "\n",
            r#"{"id": "b", "video": "v.mp4", "query": [3, 2], "models": "/own", "device": "cpu"}"#,
            "\n"
        ));
        let d = Defaults {
            models: Some("/shared/models".into()),
            device: Some("cuda".into()),
        };
        let jobs = load(&p, &d).unwrap();
        let gen = |j: &Job| match j.args_in(Path::new("/o")).unwrap() {
            JobArgs::Generate(g) => g,
            JobArgs::Track(_) => panic!("not generate"),
        };
        let (a, b) = (gen(&jobs[0]), gen(&jobs[1]));
        assert_eq!(a.models, Path::new("/shared/models"));
        assert_eq!(format!("{:?}", a.device), "Cuda");
        assert_eq!(b.models, Path::new("/own"));
        assert_eq!(format!("{:?}", b.device), "Cpu");
        // Without --models a job must name its model folder: clap says so.
        let e = load_err(r#"{"id": "a", "video": "v.mp4", "query": [3, 2]}"#);
        assert!(
            e.contains("jobs.jsonl:1: job \"a\"") && e.contains("--models"),
            "{e}"
        );
    }

    #[test]
    fn bad_lines_are_named_by_file_and_line() {
        let ok = r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m"}"#;
        for (text, needles) in [
            (format!("{ok}\nnot json\n"), vec!["jobs.jsonl:2:", "not a JSON object"]),
            (format!("{ok}\n[1, 2]\n"), vec!["jobs.jsonl:2:", "not a JSON object"]),
            (
                format!("{ok}\n\n{ok}\n"),
                vec!["jobs.jsonl:3:", "\"a\" is also the id of line 1"],
            ),
            (
                r#"{"video": "v.mp4"}"#.to_string(),
                vec!["jobs.jsonl:1:", "no \"id\""],
            ),
            (
                r#"{"id": "../x", "video": "v.mp4"}"#.to_string(),
                vec!["jobs.jsonl:1:", "id \"../x\""],
            ),
            (
                r#"{"id": "status", "video": "v.mp4"}"#.to_string(),
                vec!["status folder"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m", "stepz": 2}"#
                    .to_string(),
                vec!["job \"a\"", "unknown key \"stepz\"", "proxypose generate"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m", "steps": -2}"#
                    .to_string(),
                vec!["job \"a\"", "--steps"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "points": "p.json", "models": "m"}"#
                    .to_string(),
                vec!["job \"a\"", "--query", "cannot be used with"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m", "out": "x.mp4"}"#
                    .to_string(),
                vec!["\"out\" is set by batch", "DIR/a/proxy.mp4"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m", "track": "t.json"}"#
                    .to_string(),
                vec!["\"track\": give true", "DIR/a/track.json"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m", "force": true}"#
                    .to_string(),
                vec!["batch (--force)"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m", "pad_short": 1}"#
                    .to_string(),
                vec!["\"pad_short\" is a switch"],
            ),
            (
                r#"{"id": "a", "video": "v.mp4", "query": {"u": 1}, "models": "m"}"#.to_string(),
                vec!["\"query\": give a string"],
            ),
            (
                r#"{"id": "a", "proxy": "p.mp4", "video": "v.mp4"}"#.to_string(),
                vec!["\"source\""],
            ),
            (
                r#"{"id": "a", "proxy": "p.mp4", "steps": 3}"#.to_string(),
                vec!["unknown key \"steps\"", "proxypose track"],
            ),
            (r#"{"id": "a"}"#.to_string(), vec!["give \"video\""]),
            (
                r#"{"id": "a", "video": "v.mp4", "query": [3, 2], "models": "m", "steps": 0}"#
                    .to_string(),
                vec!["\"steps\": 0 only prepares"],
            ),
            ("\n\n".to_string(), vec!["no jobs"]),
        ] {
            let e = load_err(&text);
            for n in needles {
                assert!(e.contains(n), "{text:?}: {e:?} lacks {n:?}");
            }
            assert!(!e.contains('\n'), "{e:?}");
        }
    }
}
