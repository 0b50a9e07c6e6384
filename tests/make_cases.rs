//! `make_cases`: writes the project's own proxy cases (see `cases.rs`) in the
//! sample cases' layout, for the browser tests and for anyone without
//! `../shared/data/cases`.
//!
//! ```text
//! make_cases --version             the generator version (the cache key)
//! make_cases list [--samples]      the specs, as a JSON array
//! make_cases gen DIR [--samples] [--jobs N] [--force] [NAME...]
//! ```
//!
//! `gen` writes `DIR/NAME/video.mp4` and `DIR/NAME/gt.json` for every case
//! (or the six sample-like ones, or the ones named), skipping those already
//! there from this generator version and spec unless `--force`; `--jobs`
//! cases are made at a time (default 2). It prints one line per case.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use proxypose_e2e::cases::{
    all_cases, face_counts, is_current, sample_cases, trajectory, write_case, CaseSpec,
    GENERATOR_VERSION,
};

const USAGE: &str = "usage: make_cases --version | list [--samples] | gen DIR [--samples] [--jobs N] [--force] [NAME...]";

fn fail(msg: &str) -> ! {
    eprintln!("make_cases: {msg}");
    std::process::exit(2);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("--version") => println!("{GENERATOR_VERSION}"),
        Some("list") => list(&args[1..]),
        Some("gen") => generate(&args[1..]),
        Some("--help" | "-h") => println!("{USAGE}"),
        _ => fail(USAGE),
    }
}

/// The cases named by the options (`--samples`, names), in list order.
fn select(samples: bool, names: &[String]) -> Vec<CaseSpec> {
    let set = if samples { sample_cases() } else { all_cases() };
    for n in names {
        if !set.iter().any(|c| c.name == n) {
            fail(&format!("no case named '{n}' (make_cases list)"));
        }
    }
    set.into_iter()
        .filter(|c| names.is_empty() || names.iter().any(|n| n == c.name))
        .collect()
}

fn list(args: &[String]) {
    let mut samples = false;
    for a in args {
        match a.as_str() {
            "--samples" => samples = true,
            _ => fail(USAGE),
        }
    }
    let specs: Vec<serde_json::Value> = select(samples, &[])
        .iter()
        .map(|c| {
            let mut v = c.to_json();
            // What the views are, for the test reports.
            let faces = face_counts(c, &trajectory(c), 1.0);
            v["min_faces_last_10"] = faces[faces.len().saturating_sub(10)..]
                .iter()
                .min()
                .copied()
                .into();
            v
        })
        .collect();
    println!(
        "{}",
        serde_json::to_string_pretty(&specs).expect("serialisable")
    );
}

fn generate(args: &[String]) {
    let mut dir: Option<PathBuf> = None;
    let (mut samples, mut force, mut jobs) = (false, false, 2usize);
    let mut names = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--samples" => samples = true,
            "--force" => force = true,
            "--jobs" => {
                jobs = it
                    .next()
                    .and_then(|n| n.parse().ok())
                    .filter(|&n| n > 0)
                    .unwrap_or_else(|| fail("--jobs takes a positive number"))
            }
            s if s.starts_with('-') => fail(USAGE),
            s if dir.is_none() => dir = Some(PathBuf::from(s)),
            s => names.push(s.to_string()),
        }
    }
    let dir = dir.unwrap_or_else(|| fail(USAGE));
    let todo: Vec<CaseSpec> = select(samples, &names)
        .into_iter()
        .filter(|c| force || !is_current(c, &dir.join(c.name)))
        .collect();
    let next = AtomicUsize::new(0);
    let errors = Mutex::new(Vec::new());
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..jobs.min(todo.len()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(c) = todo.get(i) else { break };
                let t = Instant::now();
                match write_case(c, &dir.join(c.name)) {
                    Ok(()) => eprintln!(
                        "make_cases: {} ({}x{}, {} frames) in {:.1} s",
                        Path::new(&dir).join(c.name).display(),
                        c.width,
                        c.height,
                        c.frames,
                        t.elapsed().as_secs_f64()
                    ),
                    Err(e) => errors.lock().unwrap().push(e),
                }
            });
        }
    });
    let errors = errors.into_inner().unwrap();
    if !errors.is_empty() {
        fail(&errors.join("\n"));
    }
    eprintln!(
        "make_cases: {} made, {} already current, in {:.1} s ({GENERATOR_VERSION})",
        todo.len(),
        select(samples, &names).len() - todo.len(),
        t0.elapsed().as_secs_f64()
    );
}
