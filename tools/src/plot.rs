//! A small SVG line-plot writer for the demo: stacked panels of time series
//! with axes, ticks and a legend.
//!
//! Written here rather than with plotters because plotters lays out text
//! through system fonts (fontconfig/freetype) that a fresh machine lacks;
//! SVG leaves text rendering to the viewer.

use std::fmt::Write as _;

/// One curve: a label, an SVG colour and its points (x, y).
pub struct Series {
    /// Legend text.
    pub label: String,
    /// SVG colour.
    pub color: String,
    /// Points; NaN y values break the line.
    pub points: Vec<(f64, f64)>,
    /// Dashed (for setpoints).
    pub dashed: bool,
}

/// One panel: a title, a y-axis label and its curves.
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// Y-axis label.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
}

const W: f64 = 1000.0;
const PANEL_H: f64 = 260.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 170.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 40.0;

fn range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in &panel.series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if y1 - y0 < 1e-9 {
        y0 -= 0.5;
        y1 += 0.5;
    }
    let pad = 0.05 * (y1 - y0);
    ((x0, x1.max(x0 + 1e-9)), (y0 - pad, y1 + pad))
}

/// The SVG document of `panels` stacked vertically, x label `x_label`.
pub fn svg(title: &str, x_label: &str, panels: &[Panel]) -> String {
    let h = panels.len() as f64 * (PANEL_H + TOP + BOTTOM) + 30.0;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        out,
        r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="20" font-size="16" text-anchor="middle">{title}</text>"#,
        W / 2.0
    );
    for (k, p) in panels.iter().enumerate() {
        let oy = 30.0 + k as f64 * (PANEL_H + TOP + BOTTOM) + TOP;
        let pw = W - LEFT - RIGHT;
        let ((x0, x1), (y0, y1)) = range(p);
        let sx = |x: f64| LEFT + (x - x0) / (x1 - x0) * pw;
        let sy = |y: f64| oy + PANEL_H - (y - y0) / (y1 - y0) * PANEL_H;
        let _ = writeln!(
            out,
            r##"<text x="{LEFT}" y="{}" font-size="14">{}</text>"##,
            oy - 8.0,
            p.title
        );
        let _ = writeln!(
            out,
            r##"<rect x="{LEFT}" y="{oy}" width="{pw}" height="{PANEL_H}" fill="none" stroke="#444"/>"##
        );
        for i in 0..=5 {
            let fx = x0 + (x1 - x0) * i as f64 / 5.0;
            let fy = y0 + (y1 - y0) * i as f64 / 5.0;
            let _ = writeln!(
                out,
                r##"<line x1="{0}" y1="{oy}" x2="{0}" y2="{1}" stroke="#ddd"/><text x="{0}" y="{2}" text-anchor="middle">{3:.1}</text>"##,
                sx(fx),
                oy + PANEL_H,
                oy + PANEL_H + 15.0,
                fx
            );
            let _ = writeln!(
                out,
                r##"<line x1="{LEFT}" y1="{0}" x2="{1}" y2="{0}" stroke="#ddd"/><text x="{2}" y="{3}" text-anchor="end">{4:.3}</text>"##,
                sy(fy),
                LEFT + pw,
                LEFT - 5.0,
                sy(fy) + 4.0,
                fy
            );
        }
        let _ = writeln!(
            out,
            r#"<text x="{}" y="{}" text-anchor="middle">{x_label}</text><text transform="translate(15,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            LEFT + pw / 2.0,
            oy + PANEL_H + 32.0,
            oy + PANEL_H / 2.0,
            p.y_label
        );
        for (i, s) in p.series.iter().enumerate() {
            let mut d = String::new();
            let mut pen_down = false;
            for &(x, y) in &s.points {
                if !(x.is_finite() && y.is_finite()) {
                    pen_down = false;
                    continue;
                }
                let _ = write!(
                    d,
                    "{}{:.1},{:.1} ",
                    if pen_down { "L" } else { "M" },
                    sx(x),
                    sy(y)
                );
                pen_down = true;
            }
            let dash = if s.dashed {
                r#" stroke-dasharray="5,3""#
            } else {
                ""
            };
            let _ = writeln!(
                out,
                r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.3"{dash}/>"#,
                s.color
            );
            let ly = oy + 12.0 + i as f64 * 15.0;
            let _ = writeln!(
                out,
                r#"<line x1="{0}" y1="{1}" x2="{2}" y2="{1}" stroke="{3}" stroke-width="2"{dash}/><text x="{4}" y="{5}">{6}</text>"#,
                LEFT + pw + 10.0,
                ly,
                LEFT + pw + 30.0,
                s.color,
                LEFT + pw + 35.0,
                ly + 4.0,
                s.label
            );
        }
    }
    out.push_str("</svg>\n");
    out
}

/// A colour per joint index.
pub fn color(i: usize) -> String {
    const C: [&str; 8] = [
        "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    ];
    C[i % C.len()].to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_path_per_series_and_breaks_on_nan() {
        let p = Panel {
            title: "t".into(),
            y_label: "y".into(),
            series: vec![
                Series {
                    label: "a".into(),
                    color: color(0),
                    points: vec![(0.0, 1.0), (1.0, 2.0), (2.0, f64::NAN), (3.0, 1.0)],
                    dashed: false,
                },
                Series {
                    label: "b".into(),
                    color: color(1),
                    points: vec![(0.0, 0.0), (3.0, 0.5)],
                    dashed: true,
                },
            ],
        };
        let s = svg("demo", "t [s]", &[p]);
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<path").count(), 2);
        // The NaN splits series a into two sub-paths.
        let a = s
            .lines()
            .find(|l| l.starts_with("<path") && l.contains("#1f77b4"))
            .unwrap();
        assert_eq!(a.matches('M').count(), 2, "{a}");
        assert!(s.contains("stroke-dasharray"));
    }
}
