//! `--shard K/N` over a partitioned dataset, and the part files the sharded commands write
//! (`docs/scale.md`): the dataset is a list of trace files and directories, a directory read as
//! its `.parquet`, `.pq` and `.csv` files in name order; shard K of N takes the contiguous block
//! of files `⌊(K−1)·F/N⌋ .. ⌊K·F/N⌋`, so the parts in K order hold the rows of the unsharded
//! output in its order, and `merge` concatenates them.

use std::path::{Path, PathBuf};

/// One shard of N, K from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 1 ≤ k ≤ n.
    pub k: usize,
    /// Number of shards, ≥ 1.
    pub n: usize,
}

/// Most shards: far beyond any array job, small enough that a typo is caught.
const MAX_SHARDS: usize = 1_000_000;

/// `--shard K/N`: whole numbers with 1 ≤ K ≤ N ≤ 10^6.
pub fn parse(s: &str) -> Result<Shard, String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("{s:?} is not K/N (for example 3/8)"))?;
    let num = |x: &str, what: &str| {
        x.trim()
            .parse::<usize>()
            .map_err(|e| format!("{s:?}: {what} {x:?} is not a whole number: {e}"))
    };
    let (k, n) = (num(k, "K")?, num(n, "N")?);
    if n == 0 || n > MAX_SHARDS {
        return Err(format!(
            "{s}: N is out of range: must be in [1, {MAX_SHARDS}]"
        ));
    }
    if k == 0 || k > n {
        return Err(format!(
            "{s}: K is out of range: must be in [1, N] = [1, {n}]"
        ));
    }
    Ok(Shard { k, n })
}

impl Shard {
    /// This shard's block of `files`, with each file's index in the whole list.
    pub fn select<T: Clone>(&self, files: &[T]) -> Vec<(usize, T)> {
        let f = files.len();
        let (lo, hi) = ((self.k - 1) * f / self.n, self.k * f / self.n);
        (lo..hi).map(|i| (i, files[i].clone())).collect()
    }

    /// The part file of `out` this shard writes: `name.part-K-of-N.ext` beside it.
    pub fn part_path(&self, out: &Path) -> PathBuf {
        let stem = out
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let name = match out.extension() {
            Some(e) => format!(
                "{stem}.part-{}-of-{}.{}",
                self.k,
                self.n,
                e.to_string_lossy()
            ),
            None => format!("{stem}.part-{}-of-{}", self.k, self.n),
        };
        out.with_file_name(name)
    }
}

/// The shard of the selection `shard`, or every file when there is none.
pub fn select(shard: Option<Shard>, files: &[PathBuf]) -> Vec<(usize, PathBuf)> {
    shard.unwrap_or(Shard { k: 1, n: 1 }).select(files)
}

/// The trace files of a dataset: files as given, directories expanded to their trace files in
/// name order.
pub fn dataset_files(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut inside: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && dataset::TraceFormat::from_path(f).is_ok())
                .collect();
            inside.sort();
            if inside.is_empty() {
                anyhow::bail!(
                    "{}: no .parquet, .pq or .csv file in this directory",
                    p.display()
                );
            }
            files.extend(inside);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

/// The output a command writes: `out` itself, or this shard's part of it.
pub fn output(shard: Option<Shard>, out: &Path) -> PathBuf {
    match shard {
        Some(s) => s.part_path(out),
        None => out.to_path_buf(),
    }
}

/// `merge`: the parts of `out` (`name.part-K-of-N.ext` beside it, all K of one N) in K order.
pub fn parts_of(out: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let dir = match out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = out
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    let prefix = format!("{stem}.part-");
    let mut found: Vec<(usize, usize, PathBuf)> = Vec::new();
    for e in std::fs::read_dir(&dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))? {
        let path = e?.path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let Some(rest) = name
            .strip_prefix(&prefix)
            .and_then(|r| r.strip_suffix(&ext))
        else {
            continue;
        };
        let Some((k, n)) = rest.split_once("-of-") else {
            continue;
        };
        if let (Ok(k), Ok(n)) = (k.parse::<usize>(), n.parse::<usize>()) {
            found.push((n, k, path));
        }
    }
    let Some(&(n, _, _)) = found.first() else {
        anyhow::bail!(
            "no part of {} ({prefix}K-of-N{ext}) in {}",
            out.display(),
            dir.display()
        );
    };
    if let Some((m, _, p)) = found.iter().find(|(m, _, _)| *m != n) {
        anyhow::bail!(
            "{} is a part of {m} shards, another part is of {n}",
            p.display()
        );
    }
    found.sort_by_key(|(_, k, _)| *k);
    let ks: Vec<usize> = found.iter().map(|(_, k, _)| *k).collect();
    if ks != (1..=n).collect::<Vec<_>>() {
        let missing: Vec<String> = (1..=n)
            .filter(|k| !ks.contains(k))
            .map(|k| k.to_string())
            .collect();
        anyhow::bail!(
            "{}: parts of {n} shards, but {} missing",
            out.display(),
            if missing.is_empty() {
                "one is repeated or out of range".to_owned()
            } else {
                format!("shard {} is", missing.join(", "))
            }
        );
    }
    Ok(found.into_iter().map(|(_, _, p)| p).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_ranges_are_checked() {
        assert_eq!(parse("3/8"), Ok(Shard { k: 3, n: 8 }));
        assert_eq!(parse("1/1"), Ok(Shard { k: 1, n: 1 }));
        for bad in [
            "0/4",
            "5/4",
            "1/0",
            "3",
            "a/4",
            "-1/4",
            "1/2000000",
            "1.5/4",
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
        assert!(parse("5/4").unwrap_err().contains("K is out of range"));
    }

    #[test]
    fn shards_cover_the_files_once_in_order() {
        let files: Vec<usize> = (0..10).collect();
        for n in 1..=12 {
            let all: Vec<usize> = (1..=n)
                .flat_map(|k| Shard { k, n }.select(&files))
                .map(|(i, f)| {
                    assert_eq!(i, f);
                    f
                })
                .collect();
            assert_eq!(all, files, "{n} shards");
        }
    }

    #[test]
    fn part_names() {
        let s = Shard { k: 2, n: 4 };
        assert_eq!(
            s.part_path(Path::new("out/fits.csv")),
            Path::new("out/fits.part-2-of-4.csv")
        );
    }
}

/// Arguments of `merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The merged output (.csv or .parquet); its parts are the `NAME.part-K-of-N.EXT` files
    /// beside it that `--shard K/N` wrote, all N of them.
    pub out: PathBuf,
}

/// Runs `merge`: the parts in K order, concatenated, written atomically.
pub fn merge(a: &MergeArgs) -> anyhow::Result<()> {
    let parts = parts_of(&a.out)?;
    dataset::merge_tables(&parts, &a.out)?;
    println!("{}: merged {} parts", a.out.display(), parts.len());
    Ok(())
}
