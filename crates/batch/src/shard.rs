//! Shards: share `I` of `N` of a batch's logs, chosen by a hash of each log's name so that every
//! machine of a job array takes the same share whatever order the logs are listed in.

use serde::{Deserialize, Serialize};

/// Share `index` of `count` of a batch's logs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    // Fields in the summary's (alphabetical) key order.
    /// N: how many shares the batch is split into.
    pub count: u64,
    /// I: which share, 0 ≤ I < N.
    pub index: u64,
}

impl Shard {
    /// Whether the log named `name` is in this share: FNV-1a of the name, mod `count` (stable
    /// across machines, runs and listing orders).
    pub fn takes(&self, name: &str) -> bool {
        if self.count == 0 {
            return false;
        }
        let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
        hash % self.count == self.index
    }

    /// Whether this is a share at all: N ≥ 1 and 0 ≤ I < N.
    pub fn is_valid(&self) -> bool {
        self.count > 0 && self.index < self.count
    }

    /// `I/N` with 0 ≤ I < N.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}` is not I/N (e.g. 0/4)"))?;
        let num = |v: &str| {
            v.trim()
                .parse::<u64>()
                .map_err(|_| format!("`{v}` in `{s}` is not a whole number"))
        };
        let shard = Shard {
            index: num(i)?,
            count: num(n)?,
        };
        if !shard.is_valid() {
            return Err(format!("`{s}`: I/N needs N ≥ 1 and 0 ≤ I < N"));
        }
        Ok(shard)
    }

    /// A file name for this shard's own side file: `STEM.shard-I-of-N.EXT`.
    pub fn file_name(&self, stem: &str, ext: &str) -> String {
        format!("{stem}.shard-{}-of-{}.{ext}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_log_is_in_exactly_one_shard() {
        let names: Vec<String> = (0..200)
            .map(|k| format!("logs/{k}/run.{}", k * 7))
            .collect();
        for n in [1u64, 2, 3, 7] {
            let mut sizes = vec![0usize; n as usize];
            for name in &names {
                let takers: Vec<u64> = (0..n)
                    .filter(|&i| Shard { index: i, count: n }.takes(name))
                    .collect();
                assert_eq!(takers.len(), 1, "{name} in {takers:?} of {n}");
                sizes[takers[0] as usize] += 1;
            }
            // A fair split: no shard empty or holding more than twice its share.
            assert!(
                sizes
                    .iter()
                    .all(|&s| s > 0 && s <= 2 * names.len() / n as usize),
                "{sizes:?}"
            );
        }
        assert_eq!(Shard::parse("2/7"), Ok(Shard { index: 2, count: 7 }));
        for bad in ["7/7", "1/0", "a/3", "3", "-1/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_split_is_pinned() {
        // The hash is part of the contract between the machines of a job array (and between
        // versions: a rerun of shard I must take the same logs): FNV-1a, mod N.
        let two = Shard { index: 0, count: 2 };
        let taken: Vec<bool> = ["sample", "sim-paper-basic", "sim-multirotor", "a/b"]
            .iter()
            .map(|n| two.takes(n))
            .collect();
        assert_eq!(taken, [false, true, true, false]);
        // Mod 2 sees only the hash's lowest bit; mod 7 all of it.
        let names = [
            "sample",
            "sim-paper-basic",
            "sim-multirotor",
            "a/b",
            "logs/7/run.49",
        ];
        let shard_of = |n: &str| (0..7).find(|&i| Shard { index: i, count: 7 }.takes(n));
        let shards: Vec<Option<u64>> = names.iter().map(|n| shard_of(n)).collect();
        assert_eq!(shards, [Some(5), Some(3), Some(3), Some(3), Some(1)]);
        assert_eq!(
            two.file_name("summary", "json"),
            "summary.shard-0-of-2.json"
        );
    }
}
