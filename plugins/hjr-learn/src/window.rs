//! The GP's data in a loop: the newest `learning.max_samples` samples, and besides them every
//! sample whose measurement left the bound and whose contraction no landing has released yet
//! (pinned).
//!
//! Under `release = "learned"` a contracted level comes back only with an update whose data
//! held every measurement that left the bound (`Contraction::land` asks for their indices). A
//! window of the newest samples alone drops such a measurement once it is older than the
//! window, and then no update could release the level by that rule; releasing anyway flies
//! `L = 0` on a value solved for a bound the data had broken. So the window evicts the oldest
//! sample that is not pinned instead, and grows only while every older one is.

use std::collections::VecDeque;

/// Samples, each with its measurement's index among all observed.
#[derive(Debug, Clone)]
pub struct SampleWindow<T> {
    max: usize,
    samples: VecDeque<(usize, T)>,
    /// The most samples kept at once that a window of the newest `max` would have dropped.
    pinned_most: usize,
}

/// What an update is fitted to: the window's samples and their indices, oldest first.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot<T> {
    pub indices: Vec<usize>,
    pub samples: Vec<T>,
    /// How many of them a window of the newest `max` would have dropped.
    pub pinned: usize,
}

impl<T: Clone> SampleWindow<T> {
    pub fn new(max: usize) -> SampleWindow<T> {
        SampleWindow { max, samples: VecDeque::new(), pinned_most: 0 }
    }

    /// Adds the sample of measurement `index` (indices increase); over `max`, drops the
    /// oldest samples that `pinned` does not keep, never the one just added.
    pub fn push(&mut self, index: usize, sample: T, pinned: impl Fn(usize) -> bool) {
        if let Some(&(last, _)) = self.samples.back() {
            debug_assert!(last < index, "indices increase");
        }
        self.samples.push_back((index, sample));
        while self.samples.len() > self.max {
            let newest = self.samples.len() - 1;
            match self.samples.iter().take(newest).position(|&(i, _)| !pinned(i)) {
                Some(oldest) => drop(self.samples.remove(oldest)),
                None => break,
            }
        }
        self.pinned_most = self.pinned_most.max(self.past_window());
    }

    /// Samples kept that a window of the newest `max` would have dropped.
    fn past_window(&self) -> usize {
        let newest = self.samples.back().map_or(0, |&(i, _)| i);
        self.samples.iter().filter(|&&(i, _)| i + self.max <= newest).count()
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The most samples kept at once past the newest `max` (pinned ones), over the run.
    pub fn pinned_most(&self) -> usize {
        self.pinned_most
    }

    pub fn snapshot(&self) -> Snapshot<T> {
        Snapshot {
            indices: self.samples.iter().map(|&(i, _)| i).collect(),
            samples: self.samples.iter().map(|(_, s)| s.clone()).collect(),
            pinned: self.past_window(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_keeps_the_newest_and_every_pinned_sample() {
        let mut w = SampleWindow::new(3);
        let pinned = |i: usize| i == 1;
        for i in 0..6 {
            w.push(i, i as f64, pinned);
        }
        // Plain: 3, 4, 5. Sample 1 is pinned, so 3 is what goes instead.
        assert_eq!(w.snapshot().indices, [1, 4, 5]);
        assert_eq!(w.snapshot().samples, [1.0, 4.0, 5.0]);
        assert_eq!(w.pinned_most(), 1);
        // Released: the next push drops it first, as the oldest.
        w.push(6, 6.0, |_| false);
        assert_eq!(w.snapshot().indices, [4, 5, 6]);
        assert_eq!(w.pinned_most(), 1);
    }

    #[test]
    fn the_window_grows_only_while_every_older_sample_is_pinned_and_shrinks_after() {
        let mut w = SampleWindow::new(2);
        for i in 0..4 {
            w.push(i, (), |_| true);
        }
        assert_eq!(w.len(), 4, "nothing may go: the newest stays too");
        w.push(4, (), |i| i == 3);
        assert_eq!(w.snapshot().indices, [3, 4]);
        assert_eq!(w.pinned_most(), 2, "0 and 1, while 3 was the newest");
    }
}
