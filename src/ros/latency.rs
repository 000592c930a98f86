//! Impact-to-fragments latency: from an Impact's arrival at the node (its
//! subscription callback) to the hand-off of the first FragmentArray
//! published after the step that applied it (the publishing thread sends it
//! within microseconds unless its queue is busy). For an impact that breaks
//! an object, that FragmentArray carries the new fragments, so the latency
//! includes the hit's whole spring window; for one that does not, it is at
//! most a step plus the fragments period.

use std::collections::VecDeque;
use std::time::Instant;

use serde::Serialize;

/// Latencies kept for the quantiles: the most recent ones.
pub const WINDOW: usize = 1024;

/// The latencies of the impacts so far.
#[derive(Debug, Default)]
pub struct Latency {
    /// Arrival times of accepted impacts whose FragmentArray has not gone out.
    waiting: Vec<Instant>,
    /// The last [`WINDOW`] latencies, s.
    recent: VecDeque<f64>,
    /// Impacts timed.
    count: u64,
    /// Largest latency, s.
    max: f64,
}

/// What [`Latency`] measured (in the node's report and on /diagnostics).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Impacts timed (each from its arrival to the first FragmentArray after
    /// the step that applied it).
    pub count: u64,
    /// Median over the last [`WINDOW`] impacts, ms (0 when none).
    pub p50_ms: f64,
    /// 99th percentile (nearest rank) over the last [`WINDOW`] impacts, ms.
    pub p99_ms: f64,
    /// Largest since the start, ms.
    pub max_ms: f64,
}

impl Latency {
    /// An impact that arrived at `at` was accepted for the next step.
    pub fn accepted(&mut self, at: Instant) {
        self.waiting.push(at);
    }

    /// A FragmentArray was handed to the publisher at `now`: every impact
    /// applied before it is timed.
    pub fn fragments_sent(&mut self, now: Instant) {
        for at in self.waiting.drain(..) {
            let s = now.saturating_duration_since(at).as_secs_f64();
            self.count += 1;
            self.max = self.max.max(s);
            if self.recent.len() == WINDOW {
                self.recent.pop_front();
            }
            self.recent.push_back(s);
        }
    }

    /// The quantile `q` (0..=1, nearest rank) of the recent latencies, s.
    fn quantile(&self, q: f64) -> f64 {
        let mut v: Vec<f64> = self.recent.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        quantile(&v, q)
    }

    /// Count, median, 99th percentile and maximum, ms.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            count: self.count,
            p50_ms: self.quantile(0.5) * 1e3,
            p99_ms: self.quantile(0.99) * 1e3,
            max_ms: self.max * 1e3,
        }
    }
}

/// The quantile `q` (0..=1, nearest rank) of `sorted` (ascending); 0 if empty.
pub(super) fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn latencies_are_timed_at_the_first_fragments_after_their_step() {
        let mut l = Latency::default();
        assert_eq!(l.summary(), LatencySummary::default());
        let t0 = Instant::now();
        // Nothing waits: a FragmentArray times nothing.
        l.fragments_sent(t0 + Duration::from_millis(1));
        assert_eq!(l.summary().count, 0);
        // 100 impacts, the k-th answered after k ms.
        for k in 1..=100u64 {
            l.accepted(t0);
            l.fragments_sent(t0 + Duration::from_millis(k));
        }
        let s = l.summary();
        assert_eq!(s.count, 100);
        assert!((s.p50_ms - 50.0).abs() < 1e-9 && (s.p99_ms - 99.0).abs() < 1e-9, "{s:?}");
        assert!((s.max_ms - 100.0).abs() < 1e-9, "{s:?}");
        // Two impacts of one step are timed by the same FragmentArray.
        l.accepted(t0);
        l.accepted(t0 + Duration::from_millis(2));
        l.fragments_sent(t0 + Duration::from_millis(3));
        assert_eq!(l.summary().count, 102);
        // The quantiles follow the last WINDOW impacts; the maximum is kept.
        for _ in 0..WINDOW {
            l.accepted(t0);
            l.fragments_sent(t0 + Duration::from_millis(5));
        }
        let s = l.summary();
        assert_eq!((s.p50_ms, s.p99_ms, s.max_ms), (5.0, 5.0, 100.0));
    }
}
