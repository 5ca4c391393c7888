//! The latency histogram plot: one step curve per distribution, both axes
//! logarithmic (latency in µs, samples per bin), drawn with plotters' SVG
//! backend like [`crate::plot`]: decade ticks, a legend in its own column.

use anyhow::{Result, anyhow};
use plotters::prelude::*;

use latency::stats::LatencyHistogram;

/// Bins per decade of latency.
const BINS_PER_DECADE: f64 = 20.0;

const WIDTH: u32 = 1120;
const HEIGHT: u32 = 520;
const LEGEND_WIDTH: u32 = 280;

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
pub fn svg(title: &str, series: &[(&str, &LatencyHistogram)]) -> Result<String> {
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
    // Whole decades on both axes; a bin of 1 sample stands clear of the
    // bottom (0.5).
    let x0 = (b0 as f64 / BINS_PER_DECADE).floor();
    let x1 = (b1 as f64 / BINS_PER_DECADE).ceil().max(x0 + 1.0);
    let y1 = (cmax as f64).log10().ceil().max(1.0);
    let (xr, yr) = (10f64.powf(x0)..10f64.powf(x1), 0.5..10f64.powf(y1));
    crate::plot::register_fonts();
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, HEIGHT)).into_drawing_area();
        let err = |e: &dyn std::fmt::Display| anyhow!("latency plot: {e}");
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let root = root
            .titled(title, ("sans-serif", 18))
            .map_err(|e| err(&e))?;
        let (plot, legend) = root.split_horizontally(WIDTH - LEGEND_WIDTH);
        let mut chart = ChartBuilder::on(&plot)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(xr.log_scale(), yr.log_scale())
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("latency (log scale)")
            .y_desc(format!(
                "samples per bin (log scale, {BINS_PER_DECADE} bins per decade)"
            ))
            .x_label_formatter(&|v| fmt_decade(v.log10().round(), "µs"))
            .y_label_formatter(&|v| fmt_decade(v.log10().round(), ""))
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(&e))?;
        for (i, ((label, h), b)) in series.iter().zip(&bins).enumerate() {
            let color = crate::plot::rgb(&crate::plot::color(i));
            let y = 30 + i as i32 * 16;
            legend
                .draw(&PathElement::new(
                    vec![(6, y), (24, y)],
                    color.stroke_width(2),
                ))
                .map_err(|e| err(&e))?;
            let text = if h.is_empty() {
                format!("{label} (no samples)")
            } else {
                format!("{label} (n = {})", h.len())
            };
            legend
                .draw(&Text::new(
                    text,
                    (30, y - 6),
                    ("sans-serif", 12).into_font(),
                ))
                .map_err(|e| err(&e))?;
            let Some((lo, counts)) = b else { continue };
            let edge = |k: i64| 10f64.powf(k as f64 / BINS_PER_DECADE);
            let mut steps = vec![(edge(*lo), 0.5)];
            for (k, &c) in counts.iter().enumerate() {
                let v = if c == 0 { 0.5 } else { c as f64 };
                let k = lo + k as i64;
                steps.push((edge(k), v));
                steps.push((edge(k + 1), v));
            }
            steps.push((edge(lo + counts.len() as i64), 0.5));
            chart
                .draw_series(LineSeries::new(steps, color.stroke_width(1)))
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    Ok(out)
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
        let s = svg("latency", &[("a", &a), ("none", &empty)]).unwrap();
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        let texts: Vec<&str> = s
            .split("<text")
            .skip(1)
            .filter_map(|t| t.split('>').nth(1))
            .map(|t| t.split('<').next().unwrap_or("").trim())
            .collect();
        assert!(texts.contains(&"none (no samples)"), "{texts:?}");
        assert!(texts.contains(&"a (n = 5)"), "{texts:?}");
        // 2 µs .. 900 µs spans the decades 1 µs .. 1000 µs.
        for t in ["1 µs", "10 µs", "100 µs", "1k µs"] {
            assert!(texts.contains(&t), "tick {t} not in {texts:?}");
        }
        // One step curve (the empty histogram draws none) in the first colour.
        assert_eq!(
            s.matches("#1F77B4").count() + s.matches("#1f77b4").count(),
            2
        );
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
