//! The reorder queue behind [`crate::SampleStream`]: decoded samples in (sensor time, rank,
//! arrival) order.
//!
//! Each role's samples nearly always come in their own order, so each role has a run (a deque
//! kept in order, O(1) to add to and take from); a sample that would break its role's run goes
//! to a heap. The queue's head is the least of the runs' fronts and the heap's top. Keys are
//! unique (every sample has its own arrival), so the samples leave in exactly the order one
//! heap of them all would give, without moving every sample through a heap's levels.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use crate::samples::{Role, Sample, ROLES};

/// A queued sample, ordered by (sensor time, rank, arrival).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Queued {
    pub(crate) time_ns: i64,
    pub(crate) arrival: u64,
    pub(crate) sample: Sample,
}

impl Queued {
    /// At equal times truth comes first, so it is known when the epoch at that time is formed.
    fn rank(&self) -> u8 {
        match self.sample {
            Sample::Truth(_) => 0,
            _ => 1,
        }
    }
    fn key(&self) -> (i64, u8, u64) {
        (self.time_ns, self.rank(), self.arrival)
    }
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.key() == other.key()
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key().cmp(&other.key())
    }
}

/// Where the queue's head is.
#[derive(Clone, Copy)]
enum Head {
    Run(usize),
    Heap,
}

/// Samples in (time, rank, arrival) order: one in-order run per role and a heap for the rest.
#[derive(Debug, Default)]
pub(crate) struct Reorder {
    runs: [VecDeque<Queued>; ROLES.len()],
    heap: BinaryHeap<Reverse<Queued>>,
}

/// The index of `role`'s run.
fn run_of(role: Role) -> usize {
    ROLES.iter().position(|&r| r == role).unwrap_or(0)
}

impl Reorder {
    /// Adds a sample of `role`.
    pub(crate) fn push(&mut self, role: Role, q: Queued) {
        let run = &mut self.runs[run_of(role)];
        if run.back().is_none_or(|b| *b < q) {
            run.push_back(q);
        } else {
            self.heap.push(Reverse(q));
        }
    }

    /// Where the least sample is.
    fn head(&self) -> Option<(Head, &Queued)> {
        let mut best = self.heap.peek().map(|Reverse(q)| (Head::Heap, q));
        for (i, run) in self.runs.iter().enumerate() {
            if let Some(q) = run.front() {
                if best.is_none_or(|(_, b)| q < b) {
                    best = Some((Head::Run(i), q));
                }
            }
        }
        best
    }

    /// The least sample.
    pub(crate) fn peek(&self) -> Option<&Queued> {
        self.head().map(|(_, q)| q)
    }

    /// Takes the least sample.
    pub(crate) fn pop(&mut self) -> Option<Queued> {
        match self.head()?.0 {
            Head::Run(i) => self.runs[i].pop_front(),
            Head::Heap => self.heap.pop().map(|Reverse(q)| q),
        }
    }

    /// The queued samples, in no particular order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = &Queued> {
        self.runs
            .iter()
            .flatten()
            .chain(self.heap.iter().map(|Reverse(q)| q))
    }

    /// Changes the queued samples with `f`, which must keep each one's key (time, rank).
    pub(crate) fn for_each_mut(&mut self, mut f: impl FnMut(&mut Sample)) {
        for q in self.runs.iter_mut().flatten() {
            f(&mut q.sample);
        }
        let mut rest = std::mem::take(&mut self.heap).into_vec();
        for Reverse(q) in rest.iter_mut() {
            f(&mut q.sample);
        }
        self.heap = BinaryHeap::from(rest);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::{ImuSample, TruthSample};

    fn imu(t: i64) -> Sample {
        Sample::Imu(ImuSample {
            time_ns: t,
            angular_velocity_radps: [0.0; 3],
            linear_acceleration_mps2: [0.0; 3],
        })
    }

    fn truth(t: i64) -> Sample {
        Sample::Truth(TruthSample {
            time_ns: t,
            heading_deg: 0.0,
            x: [0.0; 15],
            states: 0,
        })
    }

    /// Samples leave in the order one heap of them all gives, whatever order they come in.
    #[test]
    fn the_queue_gives_a_heaps_order() {
        // A deterministic mix: each role mostly in order, with jitter, repeats and truth ties.
        let mut state = 12345u64;
        let mut rand = |n: u64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % n
        };
        let mut queue = Reorder::default();
        let mut heap = BinaryHeap::new();
        let mut taken = (Vec::new(), Vec::new());
        for arrival in 0..5000u64 {
            let role = ROLES[rand(3) as usize];
            let t = arrival as i64 * 10 - rand(40) as i64;
            let q = Queued {
                time_ns: t,
                arrival,
                sample: if rand(7) == 0 { truth(t) } else { imu(t) },
            };
            queue.push(role, q);
            heap.push(Reverse(q));
            if rand(3) == 0 {
                taken.0.push(queue.pop().map(|q| q.key()));
                taken.1.push(heap.pop().map(|Reverse(q)| q.key()));
            }
        }
        assert_eq!(queue.iter().count(), heap.len());
        while let Some(Reverse(q)) = heap.pop() {
            taken.1.push(Some(q.key()));
            taken.0.push(queue.pop().map(|q| q.key()));
        }
        assert_eq!(queue.pop(), None);
        assert_eq!(taken.0, taken.1);
    }
}
