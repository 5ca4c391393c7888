//! The latency histogram plot: one step curve per distribution, both axes
//! logarithmic (latency in µs, samples per bin), hand-written SVG like
//! [`crate::plot`] (no system fonts needed).

use std::fmt::Write as _;

use super::stats::LatencyHistogram;

/// Bins per decade of latency.
const BINS_PER_DECADE: f64 = 20.0;

const W: f64 = 1000.0;
const H: f64 = 520.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 200.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 50.0;

/// Bin index of a duration in ns (bin k spans 10^(k/20) .. 10^((k+1)/20) µs).
fn bin(ns: u64) -> i64 {
    let us = (ns.max(1) as f64) * 1e-3;
    (us.log10() * BINS_PER_DECADE).floor() as i64
}

/// Counts per bin for each histogram: (first bin, counts).
fn binned(h: &LatencyHistogram) -> Option<(i64, Vec<u64>)> {
    if h.is_empty() {
        return None;
    }
    let lo = bin(h.inner().min());
    let hi = bin(h.inner().max());
    let mut counts = vec![0u64; (hi - lo + 1) as usize];
    for v in h.inner().iter_recorded() {
        let k = (bin(v.value_iterated_to()) - lo).clamp(0, hi - lo) as usize;
        counts[k] += v.count_at_value();
    }
    Some((lo, counts))
}

/// The SVG document of `series` (label, histogram); `title` above it.
/// Empty histograms are listed in the legend as "(no samples)".
pub fn svg(title: &str, series: &[(&str, &LatencyHistogram)]) -> String {
    let bins: Vec<_> = series.iter().map(|(_, h)| binned(h)).collect();
    let (mut b0, mut b1, mut cmax) = (i64::MAX, i64::MIN, 1u64);
    for (lo, counts) in bins.iter().flatten() {
        b0 = b0.min(*lo);
        b1 = b1.max(lo + counts.len() as i64);
        cmax = cmax.max(counts.iter().copied().max().unwrap_or(1));
    }
    if b0 > b1 {
        (b0, b1) = (0, 20);
    }
    // Whole decades on both axes.
    let x0 = (b0 as f64 / BINS_PER_DECADE).floor();
    let x1 = (b1 as f64 / BINS_PER_DECADE).ceil().max(x0 + 1.0);
    let y0 = -0.3; // log10(0.5): a bin of 1 sample stands clear of the axis
    let y1 = (cmax as f64).log10().ceil().max(1.0);
    let pw = W - LEFT - RIGHT;
    let ph = H - TOP - BOTTOM;
    let sx = |decade: f64| LEFT + (decade - x0) / (x1 - x0) * pw;
    let sy = |log_count: f64| TOP + ph - (log_count - y0) / (y1 - y0) * ph;

    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        out,
        r##"<rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="16" text-anchor="middle">{title}</text><rect x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>"##,
        W / 2.0
    );
    let mut d = x0;
    while d <= x1 + 1e-9 {
        let _ = writeln!(
            out,
            r##"<line x1="{0:.1}" y1="{TOP}" x2="{0:.1}" y2="{1}" stroke="#ddd"/><text x="{0:.1}" y="{2}" text-anchor="middle">{3}</text>"##,
            sx(d),
            TOP + ph,
            TOP + ph + 15.0,
            fmt_decade(d, "µs")
        );
        d += 1.0;
    }
    let mut d = 0.0;
    while d <= y1 + 1e-9 {
        let _ = writeln!(
            out,
            r##"<line x1="{LEFT}" y1="{0:.1}" x2="{1}" y2="{0:.1}" stroke="#ddd"/><text x="{2}" y="{3:.1}" text-anchor="end">{4}</text>"##,
            sy(d),
            LEFT + pw,
            LEFT - 5.0,
            sy(d) + 4.0,
            fmt_decade(d, "")
        );
        d += 1.0;
    }
    let _ = writeln!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle">latency (log scale)</text><text transform="translate(18,{}) rotate(-90)" text-anchor="middle">samples per bin (log scale, {BINS_PER_DECADE} bins per decade)</text>"#,
        LEFT + pw / 2.0,
        H - 12.0,
        TOP + ph / 2.0
    );
    for (i, ((label, h), b)) in series.iter().zip(&bins).enumerate() {
        let color = crate::plot::color(i);
        let ly = TOP + 12.0 + i as f64 * 16.0;
        let legend = if h.is_empty() {
            format!("{label} (no samples)")
        } else {
            format!("{label} (n = {})", h.len())
        };
        let _ = writeln!(
            out,
            r#"<line x1="{0}" y1="{1}" x2="{2}" y2="{1}" stroke="{3}" stroke-width="2"/><text x="{4}" y="{5}">{legend}</text>"#,
            LEFT + pw + 10.0,
            ly,
            LEFT + pw + 30.0,
            color,
            LEFT + pw + 35.0,
            ly + 4.0
        );
        let Some((lo, counts)) = b else { continue };
        let mut path = String::new();
        let base = sy(y0);
        for (k, &c) in counts.iter().enumerate() {
            let xa = sx((lo + k as i64) as f64 / BINS_PER_DECADE);
            let xb = sx((lo + k as i64 + 1) as f64 / BINS_PER_DECADE);
            let y = if c == 0 { base } else { sy((c as f64).log10()) };
            if k == 0 {
                let _ = write!(path, "M{xa:.1},{base:.1} ");
            }
            let _ = write!(path, "L{xa:.1},{y:.1} L{xb:.1},{y:.1} ");
        }
        if let Some(last) = counts.len().checked_sub(1) {
            let xe = sx((lo + last as i64 + 1) as f64 / BINS_PER_DECADE);
            let _ = write!(path, "L{xe:.1},{base:.1}");
        }
        let _ = writeln!(
            out,
            r#"<path d="{path}" fill="none" stroke="{color}" stroke-width="1.4"/>"#
        );
    }
    out.push_str("</svg>\n");
    out
}

/// `10^d` as a short label: 0.1, 1, 10, 100, 1k, … with `unit`.
fn fmt_decade(d: f64, unit: &str) -> String {
    let v = 10f64.powf(d);
    let s = if v >= 1e6 {
        format!("{}M", v / 1e6)
    } else if v >= 1e3 {
        format!("{}k", v / 1e3)
    } else if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    };
    if unit.is_empty() {
        s
    } else {
        format!("{s} {unit}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_path_per_distribution_and_decade_ticks() {
        let mut a = LatencyHistogram::new();
        for v in [2_000u64, 2_100, 2_200, 15_000, 900_000] {
            a.record(v);
        }
        let empty = LatencyHistogram::new();
        let s = svg("latency", &[("a", &a), ("none", &empty)]);
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<path").count(), 1);
        assert!(s.contains("none (no samples)"));
        assert!(s.contains("a (n = 5)"));
        // 2 µs .. 900 µs spans the decades 1 µs .. 1000 µs.
        for t in ["1 µs", "10 µs", "100 µs", "1k µs"] {
            assert!(s.contains(&format!(">{t}<")), "tick {t}");
        }
    }

    #[test]
    fn bins_are_twenty_per_decade() {
        assert_eq!(bin(1_000), 0);
        assert_eq!(bin(10_000), 20);
        assert_eq!(bin(100), -20);
        let mut h = LatencyHistogram::new();
        h.record_n(1_000, 3);
        h.record(10_000);
        let (lo, c) = binned(&h).unwrap();
        assert_eq!((lo, c.len(), c[0], c[20]), (0, 21, 3, 1));
    }
}
