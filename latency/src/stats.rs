//! Latency histograms and their summaries: count, min, p50, p90, p99,
//! p99.9, p99.99, max (and mean), all in nanoseconds, and the text table
//! `pliant latency` prints.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// Largest value a histogram tracks, ns (60 s): anything longer is a stall,
/// recorded as this value rather than lost.
pub const HIGHEST_NS: u64 = 60_000_000_000;

/// Significant decimal digits kept (3: every value within 0.1 %).
const SIGFIG: u8 = 3;

/// The percentiles every summary reports, with their JSON key stems.
pub const PERCENTILES: [(&str, f64); 5] = [
    ("p50", 0.50),
    ("p90", 0.90),
    ("p99", 0.99),
    ("p99_9", 0.999),
    ("p99_99", 0.9999),
];

/// A histogram of durations in ns (CLOCK_MONOTONIC differences), 1 ns to
/// [`HIGHEST_NS`] at 3 significant digits.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    h: Histogram<u64>,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram.
    pub fn new() -> Self {
        Self {
            h: Histogram::new_with_bounds(1, HIGHEST_NS, SIGFIG)
                .expect("1 ns ..= 60 s at 3 digits is a valid HdrHistogram range"),
        }
    }

    /// Records one duration, ns; values above [`HIGHEST_NS`] count as it.
    pub fn record(&mut self, ns: u64) {
        self.h.saturating_record(ns);
    }

    /// Records `n` samples of one duration, ns.
    pub fn record_n(&mut self, ns: u64, n: u64) {
        self.h.saturating_record_n(ns, n);
    }

    /// Samples recorded.
    pub fn len(&self) -> u64 {
        self.h.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }

    /// The value at quantile `q` (0..=1), ns.
    pub fn quantile(&self, q: f64) -> u64 {
        self.h.value_at_quantile(q)
    }

    /// The underlying HdrHistogram (for plots).
    pub fn inner(&self) -> &Histogram<u64> {
        &self.h
    }

    /// The summary; `None` when empty.
    pub fn summary(&self) -> Option<Summary> {
        if self.h.is_empty() {
            return None;
        }
        let q = |p: f64| self.h.value_at_quantile(p);
        Some(Summary {
            count: self.h.len(),
            min_ns: self.h.min(),
            p50_ns: q(0.50),
            p90_ns: q(0.90),
            p99_ns: q(0.99),
            p99_9_ns: q(0.999),
            p99_99_ns: q(0.9999),
            max_ns: self.h.max(),
            mean_ns: self.h.mean(),
        })
    }
}

/// One distribution, in ns (durations between CLOCK_MONOTONIC stamps).
/// Percentiles are HdrHistogram values at 3 significant digits (within
/// 0.1 %); `min_ns` and `max_ns` are exact to that precision too.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Samples.
    pub count: u64,
    /// Smallest, ns.
    pub min_ns: u64,
    /// Median, ns.
    pub p50_ns: u64,
    /// 90th percentile, ns.
    pub p90_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// 99.9th percentile, ns.
    pub p99_9_ns: u64,
    /// 99.99th percentile, ns.
    pub p99_99_ns: u64,
    /// Largest, ns.
    pub max_ns: u64,
    /// Mean, ns.
    pub mean_ns: f64,
}

impl Summary {
    /// The ordered values min, p50, p90, p99, p99.9, p99.99, max, ns.
    pub fn ordered(&self) -> [u64; 7] {
        [
            self.min_ns,
            self.p50_ns,
            self.p90_ns,
            self.p99_ns,
            self.p99_9_ns,
            self.p99_99_ns,
            self.max_ns,
        ]
    }
}

/// Column headers of [`row`], µs.
pub const COLUMNS: [&str; 7] = ["min", "p50", "p90", "p99", "p99.9", "p99.99", "max"];

/// The table header for rows labelled up to `label_width` characters.
pub fn header(label_width: usize) -> String {
    let mut s = format!("{:<label_width$} {:>9}", "", "count");
    for c in COLUMNS {
        s.push_str(&format!(" {c:>9}"));
    }
    s.push_str("   [µs]");
    s
}

/// One table row: `label`, the count, and the values in µs with 2 decimals;
/// an empty distribution prints dashes.
pub fn row(label: &str, label_width: usize, s: Option<&Summary>) -> String {
    let mut out = format!("{label:<label_width$}");
    match s {
        Some(s) => {
            out.push_str(&format!(" {:>9}", s.count));
            for v in s.ordered() {
                out.push_str(&format!(" {:>9.2}", v as f64 * 1e-3));
            }
        }
        None => {
            out.push_str(&format!(" {:>9}", 0));
            for _ in COLUMNS {
                out.push_str(&format!(" {:>9}", "-"));
            }
        }
    }
    out
}

/// Pliant / raw per column (min, percentiles, max), for the bench; `None`
/// where the raw value is 0.
pub fn ratios(pliant: &Summary, raw: &Summary) -> [Option<f64>; 7] {
    let p = pliant.ordered();
    let r = raw.ordered();
    core::array::from_fn(|i| (r[i] > 0).then(|| p[i] as f64 / r[i] as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_orders_percentiles_and_counts_every_sample() {
        let mut h = LatencyHistogram::new();
        assert!(h.summary().is_none());
        for v in 1..=10_000u64 {
            h.record(v * 100);
        }
        h.record(u64::MAX); // a stall: saturates, still counted
        let s = h.summary().unwrap();
        assert_eq!(s.count, 10_001);
        let o = s.ordered();
        assert!(o.windows(2).all(|w| w[0] <= w[1]), "{o:?}");
        // p50 of 100..=1_000_000 ns is 500 µs within 0.1 %.
        assert!((s.p50_ns as f64 - 500_000.0).abs() < 600.0, "{}", s.p50_ns);
        assert!(s.max_ns >= HIGHEST_NS);
    }

    #[test]
    fn ratio_is_per_column_and_skips_zero() {
        let mut a = LatencyHistogram::new();
        let mut b = LatencyHistogram::new();
        for _ in 0..10 {
            a.record(2_000);
            b.record(1_000);
        }
        let r = ratios(&a.summary().unwrap(), &b.summary().unwrap());
        assert!(r.iter().all(|x| (x.unwrap() - 2.0).abs() < 0.01), "{r:?}");
        let mut z = b.summary().unwrap();
        z.min_ns = 0;
        assert!(ratios(&a.summary().unwrap(), &z)[0].is_none());
    }

    #[test]
    fn rows_line_up_with_the_header() {
        let mut h = LatencyHistogram::new();
        h.record(12_345);
        let w = 20;
        assert_eq!(
            header(w).chars().count() - "   [µs]".chars().count(),
            row("x", w, h.summary().as_ref()).chars().count()
        );
        assert!(row("empty", w, None).contains('-'));
    }
}
