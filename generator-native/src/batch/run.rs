//! One shard's run: its jobs in file order, each built in a hidden partial
//! folder and renamed into `DIR/ID/` once complete, each recorded in the
//! shard's status file; a failing job is recorded and the shard goes on.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Result};

use super::job::{Job, JobKind};
use super::shard::Shard;
use super::status::{self, Event, JobState, Record, StatusLog};
use crate::cli::one_line;
use crate::video::{sync_dir, TEMP_SUFFIX};

/// What a shard redoes.
#[derive(Debug, Clone, Copy, Default)]
pub struct Options {
    /// Redo complete jobs and failed ones.
    pub force: bool,
    /// Run the jobs whose latest attempt failed (by default they are
    /// skipped: a missing video fails again, and on a GPU cluster every
    /// retry costs an allocation).
    pub retry_failed: bool,
}

/// What a shard did.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Jobs of this shard.
    pub jobs: usize,
    /// Ids of the jobs done now.
    pub done: Vec<String>,
    /// Ids and errors of the jobs that failed now.
    pub failed: Vec<(String, String)>,
    /// Ids of the jobs skipped, and why.
    pub skipped: Vec<(String, String)>,
    /// The shard's status file.
    pub status_file: PathBuf,
}

/// The folder a job is built in: `DIR/.ID.partial` (hidden, so that
/// nothing reading `DIR` mistakes it for a result).
pub fn partial_dir(out: &Path, id: &str) -> PathBuf {
    out.join(format!(".{id}{TEMP_SUFFIX}"))
}

/// Where a complete job's previous folder waits while `--force` replaces it.
fn old_dir(out: &Path, id: &str) -> PathBuf {
    out.join(format!(".{id}.old"))
}

/// Runs shard `shard` of `jobs` into `out`: each job of the shard, unless
/// its folder `out/ID` exists (complete) or its latest attempt failed (see
/// [`Options`]), is given a fresh partial folder (a points job keeps the one
/// an interrupted attempt left, since `generate --points` resumes point by
/// point and each of its files is whole), run by `runner` with that
/// folder, checked to hold every output it asked for, and renamed to
/// `out/ID`. A failing (or panicking) job leaves `out/ID` as it was and its
/// partial folder for a look; either way the next job runs.
pub fn run_shard(
    out: &Path,
    jobs: &[Job],
    shard: Shard,
    opts: Options,
    mut runner: impl FnMut(&Job, &Path) -> Result<()>,
) -> Result<Report> {
    std::fs::create_dir_all(out)
        .map_err(|e| anyhow!("{}: cannot create the output folder ({e})", out.display()))?;
    let mine: Vec<&Job> = jobs.iter().filter(|j| shard.takes(j.index)).collect();
    let ids: Vec<String> = mine.iter().map(|j| j.id.clone()).collect();
    let before = status::job_states(out, &status::read_all(out)?, Some(&ids));
    let mut log = StatusLog::open(out, &shard.file_stem())?;
    let name = shard.to_string();
    let mut report = Report {
        jobs: mine.len(),
        status_file: log.path().to_path_buf(),
        ..Report::default()
    };
    println!(
        "shard {name}: {} of the {} jobs; status in {}",
        mine.len(),
        jobs.len(),
        log.path().display()
    );
    for (k, (job, (_, state))) in mine.iter().zip(&before).enumerate() {
        let final_dir = out.join(&job.id);
        println!(
            "job {}/{} {} (line {}):",
            k + 1,
            mine.len(),
            job.id,
            job.line
        );
        // Held until the job's record is written (the end of this turn).
        let lock = lock_job(out, &job.id)?;
        recover_old(out, &job.id)?;
        let skip = if matches!(lock, JobLock::Busy) {
            Some("another process is running it (its lock DIR/.locks/ID is held)".to_string())
        } else if opts.force {
            None
        } else if final_dir.is_dir() {
            Some("complete: its folder exists (--force redoes it)".to_string())
        } else {
            match state {
                JobState::Failed(r) if !opts.retry_failed => Some(format!(
                    "failed before ({}) (--retry-failed runs it again)",
                    r.error.as_deref().unwrap_or("no message")
                )),
                _ => None,
            }
        };
        if let Some(reason) = skip {
            println!("  skipped: {reason}");
            let mut r = Record::now(&job.id, job.index, &name, Event::Skipped);
            r.reason = Some(reason.clone());
            log.append(&r)?;
            report.skipped.push((job.id.clone(), reason));
            continue;
        }
        log.append(&Record::now(&job.id, job.index, &name, Event::Started))?;
        let t = Instant::now();
        let outcome = attempt(out, job, &mut runner);
        let seconds = t.elapsed().as_secs_f64();
        match outcome {
            Ok(()) => {
                println!("  done in {seconds:.1} s: {}", final_dir.display());
                let mut r = Record::now(&job.id, job.index, &name, Event::Done);
                r.seconds = Some(seconds);
                log.append(&r)?;
                report.done.push(job.id.clone());
            }
            Err(error) => {
                println!("  failed after {seconds:.1} s: {error}");
                let mut r = Record::now(&job.id, job.index, &name, Event::Failed);
                r.seconds = Some(seconds);
                r.error = Some(error.clone());
                log.append(&r)?;
                report.failed.push((job.id.clone(), error));
            }
        }
    }
    Ok(report)
}

/// The lock of one job ([`lock_job`]).
enum JobLock {
    /// Held by this process while the file is open.
    Held(#[allow(dead_code)] std::fs::File), // open for its lock, never read
    /// The file system has no locks: the job runs unlocked.
    Unsupported,
    /// Another process holds it.
    Busy,
}

/// Takes the lock of job `id`: `flock` on `DIR/.locks/ID`. `None` when
/// another process holds it (two arrays over one folder, or a requeued task
/// started while the old one is still being killed): that job is left to
/// it, since two runs of one job would remove each other's partial folder.
/// The kernel releases the lock when the process ends, however it ends, so
/// a killed shard leaves no stale lock. Where the file system has no locks
/// (`ENOLCK`, some network file systems) jobs run unlocked.
fn lock_job(out: &Path, id: &str) -> Result<JobLock> {
    use std::os::fd::AsRawFd;
    let dir = out.join(".locks");
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow!("{}: cannot create the lock folder ({e})", dir.display()))?;
    let path = dir.join(id);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| anyhow!("{}: cannot open the job's lock ({e})", path.display()))?;
    // SAFETY: flock on a file descriptor this function owns.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(JobLock::Held(file));
    }
    let e = std::io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::EWOULDBLOCK) => Ok(JobLock::Busy),
        Some(libc::ENOLCK) | Some(libc::EOPNOTSUPP) => Ok(JobLock::Unsupported),
        _ => Err(anyhow!("{}: cannot lock ({e})", path.display())),
    }
}

/// One attempt at `job`: the partial folder, the run, the check, the rename.
/// The error is one line.
fn attempt(
    out: &Path,
    job: &Job,
    runner: &mut impl FnMut(&Job, &Path) -> Result<()>,
) -> std::result::Result<(), String> {
    let partial = partial_dir(out, &job.id);
    let io = |what: &str, p: &Path, e: std::io::Error| format!("{}: {what} ({e})", p.display());
    if partial.exists() && job.kind != JobKind::Points {
        std::fs::remove_dir_all(&partial)
            .map_err(|e| io("cannot remove an earlier attempt's folder", &partial, e))?;
    }
    std::fs::create_dir_all(&partial).map_err(|e| io("cannot create", &partial, e))?;
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| runner(job, &partial)));
    let failure = match run {
        Ok(Ok(())) => None,
        Ok(Err(e)) => Some(one_line(&format!("{e:#}"))),
        Err(panic) => {
            let what = crate::cli::panic_message(panic.as_ref());
            Some(format!(
                "internal error (please report): {}",
                one_line(&what)
            ))
        }
    };
    if let Some(error) = failure {
        // An empty partial folder (a job refused before any work) says
        // nothing; one with files is kept for a look.
        let _ = std::fs::remove_dir(&partial);
        return Err(error);
    }
    for name in job.output_names() {
        if !partial.join(name).exists() {
            return Err(format!(
                "{}: the job ended without writing {name}",
                partial.display()
            ));
        }
    }
    remove_temporaries(&partial).map_err(|e| io("cannot tidy", &partial, e))?;
    publish(out, &job.id, &partial)
}

/// Removes what a killed earlier attempt's writers left: files and folders
/// named `*.partial` (the suffix of every temporary output), at any depth.
fn remove_temporaries(dir: &Path) -> std::io::Result<()> {
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let p = e.path();
        let temporary = p
            .file_name()
            .is_some_and(|n| n.to_string_lossy().ends_with(TEMP_SUFFIX));
        let is_dir = e.file_type()?.is_dir();
        match (temporary, is_dir) {
            (true, true) => std::fs::remove_dir_all(&p)?,
            (true, false) => std::fs::remove_file(&p)?,
            (false, true) => remove_temporaries(&p)?,
            (false, false) => {}
        }
    }
    Ok(())
}

/// Renames `partial` to `out/ID`. A folder already there (`--force`) is
/// first moved aside to `.ID.old` and removed after: a rename cannot replace
/// a non-empty folder, and this way `out/ID` is at every moment either the
/// old complete set or the new one (or, between the two renames, absent,
/// with `.ID.old` complete: [`recover_old`] puts it back).
fn publish(out: &Path, id: &str, partial: &Path) -> std::result::Result<(), String> {
    let final_dir = out.join(id);
    let old = old_dir(out, id);
    let io = |what: &str, p: &Path, e: std::io::Error| format!("{}: {what} ({e})", p.display());
    let replacing = final_dir.exists();
    if replacing {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| io("cannot remove", &old, e))?;
        }
        std::fs::rename(&final_dir, &old)
            .map_err(|e| io("cannot move the previous outputs aside", &final_dir, e))?;
    }
    if let Err(e) = std::fs::rename(partial, &final_dir) {
        if replacing {
            let _ = std::fs::rename(&old, &final_dir);
        }
        return Err(io(
            "cannot rename the finished job into place",
            &final_dir,
            e,
        ));
    }
    sync_dir(out);
    if replacing {
        std::fs::remove_dir_all(&old).map_err(|e| io("cannot remove", &old, e))?;
    }
    Ok(())
}

/// Puts back `.ID.old` when `out/ID` is missing: a `--force` run was killed
/// between moving the complete folder aside and renaming the new one in.
fn recover_old(out: &Path, id: &str) -> Result<()> {
    let (final_dir, old) = (out.join(id), old_dir(out, id));
    if old.is_dir() && !final_dir.exists() {
        std::fs::rename(&old, &final_dir).map_err(|e| {
            anyhow!(
                "{}: cannot restore the previous outputs ({e})",
                final_dir.display()
            )
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::job::{load, Defaults};
    use super::*;

    /// Three proxy jobs run by a stand-in runner that writes the track file,
    /// fails job "b", and panics in job "c" on the first run.
    #[test]
    fn jobs_are_published_whole_recorded_and_skipped_when_complete() {
        let dir = tempfile::tempdir().unwrap();
        let jobs_path = dir.path().join("jobs.jsonl");
        std::fs::write(
            &jobs_path,
            "{\"id\": \"a\", \"proxy\": \"a.mp4\", \"csv\": true}\n\
             {\"id\": \"b\", \"proxy\": \"b.mp4\"}\n\
             {\"id\": \"c\", \"proxy\": \"c.mp4\"}\n",
        )
        .unwrap();
        let jobs = load(&jobs_path, &Defaults::default()).unwrap();
        let out = dir.path().join("out");
        let mut panic_in_c = true;
        let mut calls = vec![];
        let mut runner = |job: &Job, folder: &Path| -> Result<()> {
            calls.push(job.id.clone());
            assert_eq!(folder, partial_dir(&out, &job.id));
            std::fs::write(folder.join("track.json"), &job.id)?;
            // A writer's temporary file, which must not be published.
            std::fs::write(folder.join(".track.csv.x1.partial"), "")?;
            match job.id.as_str() {
                "a" => std::fs::write(folder.join("track.csv"), "csv")?,
                "b" => anyhow::bail!("b.mp4: no such file or folder"),
                _ if panic_in_c => {
                    panic_in_c = false;
                    panic!("c\nbroke")
                }
                _ => {}
            }
            Ok(())
        };
        let r = run_shard(&out, &jobs, Shard::WHOLE, Options::default(), &mut runner).unwrap();
        assert_eq!(r.done, ["a"]);
        assert_eq!(
            r.failed[0],
            ("b".into(), "b.mp4: no such file or folder".into())
        );
        assert_eq!(r.failed[1].1, "internal error (please report): c broke");
        let names: Vec<String> = std::fs::read_dir(out.join("a"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        assert_eq!(names, ["track.csv", "track.json"]);
        assert!(!out.join("b").exists() && !out.join("c").exists());
        assert!(partial_dir(&out, "b").join("track.json").is_file());
        // Again: a is complete, b failed before, c (which panicked) too.
        let r = run_shard(&out, &jobs, Shard::WHOLE, Options::default(), &mut runner).unwrap();
        assert!(r.done.is_empty() && r.failed.is_empty());
        assert_eq!(r.skipped.len(), 3);
        assert!(
            r.skipped[1]
                .1
                .contains("failed before (b.mp4: no such file"),
            "{:?}",
            r.skipped
        );
        // --retry-failed: b fails again, c is done now; a stays skipped.
        let retry = Options {
            retry_failed: true,
            ..Options::default()
        };
        let r = run_shard(&out, &jobs, Shard::WHOLE, retry, &mut runner).unwrap();
        assert_eq!(r.done, ["c"]);
        assert_eq!(r.failed.len(), 1);
        assert_eq!(r.skipped.len(), 1);
        // --force redoes a, replacing its folder whole.
        std::fs::write(out.join("a/extra"), "").unwrap();
        let force = Options {
            force: true,
            ..Options::default()
        };
        let r = run_shard(&out, &jobs, Shard::new(0, 2).unwrap(), force, &mut runner).unwrap();
        assert_eq!(r.jobs, 2);
        assert_eq!(r.done, ["a", "c"]);
        assert!(!out.join("a/extra").exists() && out.join("a/track.csv").is_file());
        assert!(!old_dir(&out, "a").exists());
        assert_eq!(calls, ["a", "b", "c", "b", "c", "a", "c"]);
        // Every event is in the shards' files.
        let records = status::read_all(&out).unwrap();
        let count = |e: Event| records.iter().filter(|r| r.event == e).count();
        assert_eq!(
            (
                count(Event::Started),
                count(Event::Done),
                count(Event::Failed)
            ),
            (7, 4, 3)
        );
        assert_eq!(count(Event::Skipped), 4);
        assert!(out.join("status/0-of-1.jsonl").is_file());
        assert!(out.join("status/0-of-2.jsonl").is_file());
    }

    /// A job whose lock another process holds is left to it, even with
    /// `--force`; the others run.
    #[test]
    fn a_job_locked_by_another_process_is_left_to_it() {
        let dir = tempfile::tempdir().unwrap();
        let jobs_path = dir.path().join("jobs.jsonl");
        std::fs::write(
            &jobs_path,
            "{\"id\": \"a\", \"proxy\": \"a.mp4\"}\n{\"id\": \"b\", \"proxy\": \"b.mp4\"}\n",
        )
        .unwrap();
        let jobs = load(&jobs_path, &Defaults::default()).unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir_all(&out).unwrap();
        // flock locks belong to open files, so a second open in this
        // process is "another process".
        let held = lock_job(&out, "a").unwrap();
        assert!(matches!(held, JobLock::Held(_)));
        let force = Options {
            force: true,
            ..Options::default()
        };
        let write =
            |_: &Job, f: &Path| -> Result<()> { Ok(std::fs::write(f.join("track.json"), "")?) };
        let r = run_shard(&out, &jobs, Shard::WHOLE, force, write).unwrap();
        assert_eq!(r.done, ["b"]);
        assert!(
            r.skipped[0].1.contains("another process"),
            "{:?}",
            r.skipped
        );
        drop(held);
        let r = run_shard(&out, &jobs, Shard::WHOLE, Options::default(), write).unwrap();
        assert_eq!(r.done, ["a"]);
    }

    /// A `--force` run killed between its two renames left `.ID.old` and no
    /// `ID`: the next run puts the complete folder back (and skips the job).
    #[test]
    fn a_folder_moved_aside_by_a_killed_force_run_is_restored() {
        let dir = tempfile::tempdir().unwrap();
        let jobs_path = dir.path().join("jobs.jsonl");
        std::fs::write(&jobs_path, "{\"id\": \"a\", \"proxy\": \"a.mp4\"}\n").unwrap();
        let jobs = load(&jobs_path, &Defaults::default()).unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir_all(old_dir(&out, "a")).unwrap();
        std::fs::write(old_dir(&out, "a").join("track.json"), "{}").unwrap();
        let r = run_shard(&out, &jobs, Shard::WHOLE, Options::default(), |_, _| {
            anyhow::bail!("must not run")
        })
        .unwrap();
        assert_eq!(r.skipped.len(), 1);
        assert!(out.join("a/track.json").is_file());
    }
}
