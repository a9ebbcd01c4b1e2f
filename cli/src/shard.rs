//! `--shard I/N`: the I-th (from 0) of N contiguous blocks of the selected
//! frames, so that each block keeps its previous-frame reuse and N
//! machines together render the whole sequence; `--shard auto` takes I
//! and N from a Slurm job array or a Kubernetes indexed Job.

use anyhow::{Result, bail};
use std::ops::Range;

/// Block `i` of `n` of `frames`: sizes differ by at most one, earlier blocks
/// never smaller; empty when there are fewer frames than blocks.
pub fn block(frames: Range<u32>, i: u32, n: u32) -> Range<u32> {
    let len = frames.end - frames.start;
    // q frames each, and the first r blocks one more.
    let (q, r) = (len / n, len % n);
    let start = |k: u32| frames.start + k * q + k.min(r);
    start(i)..start(i + 1)
}

/// The shard `(i, n)` of `--shard` (with `--shards` for a Kubernetes
/// index), or None without `--shard`. `env` reads an environment variable.
pub fn resolve(
    shard: Option<&str>,
    shards: Option<u32>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<(u32, u32)>> {
    let Some(s) = shard else {
        if shards.is_some() {
            bail!("--shards N goes with --shard auto (a Kubernetes indexed Job's JOB_COMPLETION_INDEX)");
        }
        return Ok(None);
    };
    let num = |what: &str, v: &str| -> Result<u32> {
        v.trim().parse::<u32>().map_err(|_| anyhow::anyhow!("--shard {s}: {what} `{v}` is not a whole number"))
    };
    let (i, n) = if s == "auto" {
        if let (Some(id), Some(count)) = (env("SLURM_ARRAY_TASK_ID"), env("SLURM_ARRAY_TASK_COUNT")) {
            let min = env("SLURM_ARRAY_TASK_MIN").unwrap_or_else(|| "0".into());
            let (id, min, count) = (
                num("SLURM_ARRAY_TASK_ID", &id)?,
                num("SLURM_ARRAY_TASK_MIN", &min)?,
                num("SLURM_ARRAY_TASK_COUNT", &count)?,
            );
            if id < min {
                bail!("--shard auto: SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}");
            }
            (id - min, count)
        } else if let Some(index) = env("JOB_COMPLETION_INDEX") {
            let Some(n) = shards else {
                bail!("--shard auto under a Kubernetes indexed Job needs --shards N (the Job's completions)");
            };
            (num("JOB_COMPLETION_INDEX", &index)?, n)
        } else {
            bail!(
                "--shard auto: no SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT (a Slurm job array) or JOB_COMPLETION_INDEX (a Kubernetes indexed Job) in the environment: give --shard I/N"
            );
        }
    } else {
        let Some((i, n)) = s.split_once('/') else { bail!("--shard {s}: use I/N (0 ≤ I < N) or auto") };
        (num("I", i)?, num("N", n)?)
    };
    if n == 0 || i >= n {
        bail!("--shard {s}: shard {i} of {n} is out of range (use 0 ≤ I < N, N ≥ 1)");
    }
    Ok(Some((i, n)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_cover_the_frames_once_in_order() {
        for (len, n) in [(240u32, 7u32), (3, 8), (10, 3), (1, 1), (5, 5)] {
            let blocks: Vec<Range<u32>> = (0..n).map(|i| block(10..10 + len, i, n)).collect();
            assert_eq!(blocks[0].start, 10);
            assert_eq!(blocks[n as usize - 1].end, 10 + len);
            for w in blocks.windows(2) {
                assert_eq!(w[0].end, w[1].start);
                assert!(w[0].len() >= w[1].len() && w[0].len() - w[1].len() <= 1, "{blocks:?}");
            }
        }
    }

    #[test]
    fn shards_come_from_the_flag_or_the_scheduler() {
        let none = |_: &str| None;
        assert_eq!(resolve(Some("2/5"), None, &none).unwrap(), Some((2, 5)));
        assert!(resolve(Some("5/5"), None, &none).unwrap_err().to_string().contains("out of range"));
        assert!(resolve(Some("0/0"), None, &none).is_err());
        assert!(resolve(Some("x/2"), None, &none).is_err());
        assert!(resolve(Some("auto"), None, &none).unwrap_err().to_string().contains("SLURM_ARRAY_TASK_ID"));
        let slurm = |k: &str| match k {
            "SLURM_ARRAY_TASK_ID" => Some("12".into()),
            "SLURM_ARRAY_TASK_MIN" => Some("10".into()),
            "SLURM_ARRAY_TASK_COUNT" => Some("4".into()),
            _ => None,
        };
        assert_eq!(resolve(Some("auto"), None, &slurm).unwrap(), Some((2, 4)));
        let k8s = |k: &str| (k == "JOB_COMPLETION_INDEX").then(|| "3".to_string());
        assert_eq!(resolve(Some("auto"), Some(8), &k8s).unwrap(), Some((3, 8)));
        assert!(resolve(Some("auto"), None, &k8s).unwrap_err().to_string().contains("--shards"));
        assert!(resolve(Some("auto"), Some(3), &k8s).is_err(), "index 3 of 3");
        assert!(resolve(None, Some(3), &none).is_err());
    }
}
