//! Status records: `DIR/status/I-of-N.jsonl`, one JSON object a line per
//! event of a job (started, done, failed, skipped), appended by the shard
//! that ran it.
//!
//! One file per shard, so that shards running at once never write to one
//! file; appended, never rewritten, so that a killed shard loses at most the
//! line it was writing (a last line without its newline is ignored when
//! read). A job's state is read from the folders and all the files together
//! ([`job_states`]): its output folder decides "done", its latest record
//! decides the rest.

use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Result};
use serde::{Deserialize, Serialize};

/// What happened to a job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Event {
    /// The job began (a record with no later one: interrupted, or running).
    Started,
    /// Its outputs are complete in `DIR/ID/`.
    Done,
    /// It failed; `error` says why.
    Failed,
    /// It was not run; `reason` says why.
    Skipped,
}

/// One line of a status file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The job's id.
    pub id: String,
    /// Its place in the jobs file, 0-based.
    pub index: usize,
    /// The shard that wrote the record, `I/N`.
    pub shard: String,
    /// What happened.
    pub event: Event,
    /// When, UTC, `YYYY-MM-DDTHH:MM:SS.mmmZ`.
    pub time: String,
    /// When, seconds since 1970 (for ordering).
    pub unix_time: f64,
    /// Done or failed: seconds since the job started.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// Failed: the error, one line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Skipped: why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The machine and process that ran it.
    pub host: String,
    /// Its process id.
    pub pid: u32,
    /// `SLURM_ARRAY_JOB_ID_SLURM_ARRAY_TASK_ID` (or `SLURM_JOB_ID`) when run by
    /// Slurm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slurm_job: Option<String>,
}

impl Record {
    /// A record of `event` for job `id` now, by this process.
    pub fn now(id: &str, index: usize, shard: &str, event: Event) -> Record {
        let t = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        let slurm_job = match (var("SLURM_ARRAY_JOB_ID"), var("SLURM_ARRAY_TASK_ID")) {
            (Some(j), Some(t)) => Some(format!("{j}_{t}")),
            _ => var("SLURM_JOB_ID"),
        };
        Record {
            id: id.to_string(),
            index,
            shard: shard.to_string(),
            event,
            time: utc_text(t),
            unix_time: t,
            seconds: None,
            error: None,
            reason: None,
            host: hostname(),
            pid: std::process::id(),
            slurm_job,
        }
    }
}

/// `unix` seconds as `YYYY-MM-DDTHH:MM:SS.mmmZ` (the civil calendar from a
/// day count, H. Hinnant's `civil_from_days`).
pub fn utc_text(unix: f64) -> String {
    let ms = (unix * 1000.0).round() as i64;
    let (days, ms_of_day) = (ms.div_euclid(86_400_000), ms.rem_euclid(86_400_000));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let s = ms_of_day / 1000;
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z",
        s / 3600,
        s / 60 % 60,
        s % 60,
        ms_of_day % 1000
    )
}

fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname writes at most
    // that many bytes.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if rc != 0 {
        return "unknown".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

/// The status folder of a batch folder.
pub fn status_dir(out: &Path) -> PathBuf {
    out.join("status")
}

/// One shard's status file, open for appending.
pub struct StatusLog {
    path: PathBuf,
    file: File,
}

impl StatusLog {
    /// Opens (creating) `DIR/status/STEM.jsonl` for appending.
    pub fn open(out: &Path, stem: &str) -> Result<StatusLog> {
        let dir = status_dir(out);
        std::fs::create_dir_all(&dir)
            .map_err(|e| anyhow!("{}: cannot create the status folder ({e})", dir.display()))?;
        let path = dir.join(format!("{stem}.jsonl"));
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| anyhow!("{}: cannot open the status file ({e})", path.display()))?;
        Ok(StatusLog { path, file })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `r` as one line in one write, flushed to disk.
    pub fn append(&mut self, r: &Record) -> Result<()> {
        let mut line = serde_json::to_string(r)?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_data())
            .map_err(|e| anyhow!("{}: cannot write ({e})", self.path.display()))
    }
}

/// Every record in `DIR/status/*.jsonl`, oldest first. A line that is not
/// a record is an error naming the file and line, except a last line without
/// its newline (a shard killed while writing it).
pub fn read_all(out: &Path) -> Result<Vec<Record>> {
    let dir = status_dir(out);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(vec![]);
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .collect();
    files.sort();
    let mut all = vec![];
    for path in files {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow!("{}: cannot read ({e})", path.display()))?;
        let complete = text.rfind('\n').map_or(0, |i| i + 1);
        for (n, line) in text[..complete].lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let r: Record = serde_json::from_str(line)
                .map_err(|e| anyhow!("{}:{}: not a status record ({e})", path.display(), n + 1))?;
            all.push(r);
        }
    }
    // Stable: records of one file with one time keep their order.
    all.sort_by(|a, b| a.unix_time.total_cmp(&b.unix_time));
    Ok(all)
}

/// Where a job stands.
#[derive(Debug, Clone, PartialEq)]
pub enum JobState {
    /// `DIR/ID/` exists: its outputs are complete.
    Done,
    /// Its latest attempt failed, with this error.
    Failed(Record),
    /// Its latest attempt started and never ended (killed, pre-empted, or
    /// still running).
    Interrupted(Record),
    /// Never run (or its folder was removed since).
    Pending,
}

/// The state of each job `ids` names (or, given none, of each job with a
/// record), in `ids`' order or by first record: the output folder decides
/// done; otherwise the latest started/done/failed record (skips change
/// nothing).
pub fn job_states(
    out: &Path,
    records: &[Record],
    ids: Option<&[String]>,
) -> Vec<(String, JobState)> {
    let mut latest: HashMap<&str, &Record> = HashMap::new();
    let mut order: Vec<String> = vec![];
    let mut seen = std::collections::HashSet::new();
    for r in records {
        if seen.insert(r.id.as_str()) {
            order.push(r.id.clone());
        }
        if r.event != Event::Skipped {
            latest.insert(&r.id, r);
        }
    }
    let ids: Vec<String> = ids.map_or(order, <[String]>::to_vec);
    ids.into_iter()
        .map(|id| {
            let state = if out.join(&id).is_dir() {
                JobState::Done
            } else {
                match latest.get(id.as_str()) {
                    Some(r) if r.event == Event::Failed => JobState::Failed((*r).clone()),
                    Some(r) if r.event == Event::Started => JobState::Interrupted((*r).clone()),
                    _ => JobState::Pending,
                }
            };
            (id, state)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_text_is_the_civil_date() {
        assert_eq!(utc_text(0.0), "1970-01-01T00:00:00.000Z");
        // 2000-02-29 (a leap day of a century leap year) 12:34:56.789.
        assert_eq!(utc_text(951_827_696.789), "2000-02-29T12:34:56.789Z");
        assert_eq!(utc_text(1_798_761_599.0), "2026-12-31T23:59:59.000Z");
    }

    #[test]
    fn states_come_from_folders_and_the_latest_records() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        let rec = |id: &str, event, t: f64| Record {
            unix_time: t,
            error: (event == Event::Failed).then(|| format!("{id} broke")),
            ..Record::now(id, 0, "0/1", event)
        };
        let mut log = StatusLog::open(out, "0-of-1").unwrap();
        for r in [
            rec("done", Event::Started, 1.0),
            rec("done", Event::Done, 2.0),
            rec("failed", Event::Started, 1.0),
            rec("failed", Event::Failed, 2.0),
            rec("failed", Event::Skipped, 3.0),
            rec("killed", Event::Started, 4.0),
            rec("retried", Event::Failed, 1.0),
        ] {
            log.append(&r).unwrap();
        }
        // Another shard's file: a later attempt, and a line cut by a kill.
        let mut other = StatusLog::open(out, "1-of-2").unwrap();
        other.append(&rec("retried", Event::Started, 5.0)).unwrap();
        std::fs::OpenOptions::new()
            .append(true)
            .open(other.path())
            .unwrap()
            .write_all(b"{\"id\": \"cut")
            .unwrap();
        std::fs::create_dir(out.join("done")).unwrap();
        let records = read_all(out).unwrap();
        assert_eq!(records.len(), 8);
        let states = job_states(out, &records, None);
        let names: Vec<_> = states.iter().map(|(id, _)| id.as_str()).collect();
        assert_eq!(names, ["done", "failed", "retried", "killed"]);
        assert_eq!(states[0].1, JobState::Done);
        assert!(
            matches!(&states[1].1, JobState::Failed(r) if r.error.as_deref() == Some("failed broke"))
        );
        assert!(matches!(states[2].1, JobState::Interrupted(_)));
        assert!(matches!(states[3].1, JobState::Interrupted(_)));
        let ids = ["killed".to_string(), "never".to_string()];
        let some = job_states(out, &records, Some(&ids));
        assert_eq!(some[1], ("never".to_string(), JobState::Pending));
        // A broken complete line is an error naming it.
        std::fs::write(out.join("status/2-of-3.jsonl"), "{}\n").unwrap();
        let e = read_all(out).unwrap_err().to_string();
        assert!(e.contains("2-of-3.jsonl:1: not a status record"), "{e}");
    }
}
