//! Which jobs a process runs: shard `I` of `N` takes the jobs whose index
//! (0-based, in the jobs file's order) is `I` modulo `N`. Interleaving,
//! rather than cutting the file into `N` runs of lines, spreads the long jobs
//! of a file sorted by video (or by anything else) over the shards.

use std::fmt;

/// Shard `index` of `count` (`index < count`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// How many shards share the jobs.
    pub count: usize,
}

impl Shard {
    /// The only shard: every job.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Shard `index` of `count`; `None` unless `index < count`.
    pub fn new(index: usize, count: usize) -> Option<Shard> {
        (index < count).then_some(Shard { index, count })
    }

    /// Parses `I/N` (`--shard`): two whole numbers, `I < N`.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("expected I/N (shard I of N, I from 0), got {s:?}"))?;
        let num = |t: &str| {
            t.trim()
                .parse::<usize>()
                .map_err(|_| format!("{t:?} in {s:?} is not a whole number >= 0"))
        };
        let (i, n) = (num(i)?, num(n)?);
        if n == 0 {
            return Err(format!("{s:?}: N must be at least 1"));
        }
        Shard::new(i, n).ok_or_else(|| {
            format!(
                "{s:?}: shard {i} of {n} does not exist (shards are numbered 0 to {})",
                n - 1
            )
        })
    }

    /// The shard of a Slurm array task, from `SLURM_ARRAY_TASK_ID`,
    /// `SLURM_ARRAY_TASK_COUNT`, `SLURM_ARRAY_TASK_MIN` and
    /// `SLURM_ARRAY_TASK_STEP` as `get` returns them: the task's place in the
    /// array, `(ID - MIN) / STEP`, of `COUNT`, so that `--array=1-8` and
    /// `--array=0-14:2` both give shards 0 to 7 of 8. `None` outside an
    /// array job. An array with gaps (`--array=1,5,9`) has no such place:
    /// that is an error asking for `--shard`.
    pub fn from_slurm(get: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, String> {
        let Some(id) = get("SLURM_ARRAY_TASK_ID") else {
            return Ok(None);
        };
        let num = |name: &str, v: &str| {
            v.trim()
                .parse::<usize>()
                .map_err(|_| format!("{name}={v:?} is not a whole number"))
        };
        let id = num("SLURM_ARRAY_TASK_ID", &id)?;
        let count = get("SLURM_ARRAY_TASK_COUNT").ok_or(
            "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not; give --shard I/N",
        )?;
        let count = num("SLURM_ARRAY_TASK_COUNT", &count)?;
        let min = match get("SLURM_ARRAY_TASK_MIN") {
            Some(v) => num("SLURM_ARRAY_TASK_MIN", &v)?,
            None => 0,
        };
        let step = match get("SLURM_ARRAY_TASK_STEP") {
            Some(v) => num("SLURM_ARRAY_TASK_STEP", &v)?.max(1),
            None => 1,
        };
        let place = id
            .checked_sub(min)
            .filter(|d| d % step == 0)
            .map(|d| d / step)
            .and_then(|i| Shard::new(i, count));
        place.map(Some).ok_or_else(|| {
            format!(
                "Slurm array task {id} (array min {min}, step {step}, {count} tasks) has no \
                 place 0 to {} in its array (an array with gaps?); give --shard I/N",
                count.saturating_sub(1)
            )
        })
    }

    /// Whether the job at `index` (0-based, in file order) is this shard's.
    pub fn takes(&self, index: usize) -> bool {
        index % self.count == self.index
    }

    /// The shard's name in file names: `I-of-N`.
    pub fn file_stem(&self) -> String {
        format!("{}-of-{}", self.index, self.count)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// Every job is in exactly one shard, whatever the job and shard counts,
    /// and the shards' sizes differ by at most one.
    #[test]
    fn every_job_is_in_exactly_one_shard() {
        for n in 1..=7 {
            for jobs in 0..=23 {
                let mut sizes = vec![0usize; n];
                for j in 0..jobs {
                    let owners: Vec<usize> = (0..n)
                        .filter(|&i| Shard::new(i, n).unwrap().takes(j))
                        .collect();
                    assert_eq!(owners.len(), 1, "job {j} of {jobs}, {n} shards: {owners:?}");
                    sizes[owners[0]] += 1;
                }
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1, "{n} shards of {jobs} jobs: {sizes:?}");
            }
        }
    }

    #[test]
    fn shard_arguments_are_checked() {
        assert_eq!(Shard::parse("1/3"), Ok(Shard { index: 1, count: 3 }));
        assert_eq!(Shard::parse(" 0 / 1 "), Ok(Shard::WHOLE));
        for (bad, needle) in [
            ("3/3", "does not exist"),
            ("0/0", "at least 1"),
            ("1", "expected I/N"),
            ("-1/3", "not a whole number"),
            ("a/b", "not a whole number"),
            ("1/2/3", "not a whole number"),
        ] {
            let e = Shard::parse(bad).unwrap_err();
            assert!(e.contains(needle), "{bad}: {e}");
        }
    }

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn the_slurm_task_id_is_offset_by_the_array_min() {
        assert_eq!(Shard::from_slurm(env(&[])), Ok(None));
        let one_based = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ];
        assert_eq!(Shard::from_slurm(env(&one_based)), Ok(Shard::new(2, 4)));
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "14"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ];
        assert_eq!(Shard::from_slurm(env(&stepped)), Ok(Shard::new(7, 8)));
        let gaps = [
            ("SLURM_ARRAY_TASK_ID", "9"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ];
        let e = Shard::from_slurm(env(&gaps)).unwrap_err();
        assert!(e.contains("give --shard"), "{e}");
        let no_count = [("SLURM_ARRAY_TASK_ID", "0")];
        assert!(Shard::from_slurm(env(&no_count)).is_err());
    }
}
