//! `pliant plot`: signals of a recording as stacked panels, drawn with
//! plotters as SVG (text left to the viewer) or PNG (its bitmap backend,
//! text rasterised from the font embedded in the binary): no font library
//! is needed either way. A signal is `SERVICE.FIELD` (`controller/status.tau_c`, or
//! `status.tau_c`): a joint field gives one curve per joint, a vector one
//! per component, a number one curve. The x axis is device time (the log
//! time), s.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use plotters::prelude::*;
use serde_json::Value;

/// The signals plotted when none are given.
pub const DEFAULT_SIGNALS: &[&str] = &[
    "hal/sensors.q_s",
    "controller/status.q_n",
    "controller/status.tau_c",
    "controller/status.f",
];

/// One curve read from a recording.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend text (`q_s joint_1`).
    pub label: String,
    /// (device time s, value).
    pub points: Vec<(f64, f64)>,
}

/// One panel: a signal and its curves.
#[derive(Debug, Clone)]
pub struct SignalPanel {
    /// The signal as given.
    pub signal: String,
    /// Its curves, in key order.
    pub curves: Vec<Curve>,
}

/// Reads `signals` from the MCAP bytes `bytes`.
pub fn read_signals(bytes: &[u8], signals: &[String]) -> Result<Vec<SignalPanel>> {
    let summary = mcap::Summary::read(bytes)?.context("the recording has no summary section")?;
    let mut wanted: Vec<(String, String, SignalPanel)> = Vec::new();
    for sig in signals {
        let (svc, field) = sig.rsplit_once('.').with_context(|| {
            format!("signal {sig:?}: accepted SERVICE.FIELD, e.g. controller/status.tau_c")
        })?;
        let topic = summary
            .channels
            .values()
            .map(|c| c.topic.clone())
            .find(|t| t.ends_with(&format!("/{svc}")))
            .with_context(|| {
                let mut topics: Vec<String> =
                    summary.channels.values().map(|c| c.topic.clone()).collect();
                topics.sort();
                format!(
                    "signal {sig:?}: no channel {svc}; the recording has {}",
                    topics.join(", ")
                )
            })?;
        wanted.push((
            topic,
            field.to_string(),
            SignalPanel {
                signal: sig.clone(),
                curves: Vec::new(),
            },
        ));
    }
    let mut series: Vec<BTreeMap<String, Vec<(f64, f64)>>> = vec![BTreeMap::new(); wanted.len()];
    for m in mcap::MessageStream::new(bytes)? {
        let m = m?;
        let idx: Vec<usize> = (0..wanted.len())
            .filter(|&i| wanted[i].0 == m.channel.topic)
            .collect();
        if idx.is_empty() {
            continue;
        }
        let v: Value = serde_json::from_slice(&m.data).context("a message that is not JSON")?;
        let t = m.log_time as f64 * 1e-9;
        for i in idx {
            match v.get(&wanted[i].1) {
                Some(Value::Object(o)) => {
                    for (k, x) in o {
                        series[i]
                            .entry(k.clone())
                            .or_default()
                            .push((t, x.as_f64().unwrap_or(f64::NAN)));
                    }
                }
                Some(x) if x.is_number() => {
                    series[i]
                        .entry(String::new())
                        .or_default()
                        .push((t, x.as_f64().unwrap_or(f64::NAN)));
                }
                _ => bail!(
                    "signal {:?}: {} has no numeric field {:?}",
                    wanted[i].2.signal,
                    wanted[i].0,
                    wanted[i].1
                ),
            }
        }
    }
    Ok(wanted
        .into_iter()
        .zip(series)
        .map(|((_, field, mut p), s)| {
            p.curves = s
                .into_iter()
                .map(|(k, mut points)| {
                    points.sort_by(|a, b| a.0.total_cmp(&b.0));
                    Curve {
                        label: if k.is_empty() {
                            field.clone()
                        } else {
                            format!("{field} {k}")
                        },
                        points,
                    }
                })
                .collect();
            p
        })
        .collect())
}

const WIDTH: u32 = 1000;
const PANEL_HEIGHT: u32 = 280;

fn size(panels: &[SignalPanel]) -> (u32, u32) {
    (WIDTH, 40 + PANEL_HEIGHT * panels.len().max(1) as u32)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    panels: &[SignalPanel],
) -> Result<()> {
    crate::plot::register_fonts();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(areas) {
        draw_panel(&area, panel).map_err(|e| anyhow::anyhow!("{}: {e}", panel.signal))?;
    }
    root.present().map_err(|e| anyhow::anyhow!("{e}"))
}

/// Draws `panels` stacked, titled `title`, into an SVG document.
pub fn svg(title: &str, panels: &[SignalPanel]) -> Result<String> {
    let mut out = String::new();
    draw(
        SVGBackend::with_string(&mut out, size(panels)).into_drawing_area(),
        title,
        panels,
    )?;
    Ok(out)
}

/// Draws `panels` as [`svg`] does into a bitmap written to `path` as PNG;
/// the text is rasterised with the embedded font
/// ([`crate::plot::register_fonts`]), so no font library is needed.
pub fn png(title: &str, panels: &[SignalPanel], path: &Path) -> Result<()> {
    let (w, h) = size(panels);
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    draw(
        BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(),
        title,
        panels,
    )
    .with_context(|| format!("cannot draw {}", path.display()))?;
    write_png(path, &rgb, (w, h)).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes 8-bit RGB pixels as a PNG file with the `png` encoder (plotters'
/// own file output would link the whole `image` crate, JPEG decoder
/// included, for this one call).
fn write_png(path: &Path, rgb: &[u8], (w, h): (u32, u32)) -> Result<()> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut encoder = ::png::Encoder::new(file, w, h);
    encoder.set_color(::png::ColorType::Rgb);
    encoder.set_depth(::png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &SignalPanel,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let finite = || {
        panel
            .curves
            .iter()
            .flat_map(|c| &c.points)
            .filter(|p| p.1.is_finite())
    };
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in finite() {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1e-3;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.signal, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
    chart
        .configure_mesh()
        .x_desc("device time, s")
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    for (i, c) in panel.curves.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(
                c.points.iter().copied().filter(|p| p.1.is_finite()),
                color.stroke_width(1),
            ))?
            .label(&c.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 11))
        .draw()?;
    Ok(())
}

/// Reads `signals` from the recording `input` and writes them as SVG to `out`.
pub fn plot_file(input: &Path, signals: &[String], out: &Path) -> Result<()> {
    let png_out = match out.extension().and_then(|e| e.to_str()) {
        Some("svg") => false,
        Some("png") => true,
        _ => bail!("--out {}: accepted FILE.svg or FILE.png", out.display()),
    };
    let bytes = std::fs::read(input).with_context(|| format!("cannot read {}", input.display()))?;
    let panels = read_signals(&bytes, signals).with_context(|| input.display().to_string())?;
    let title = input
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    if png_out {
        return png(&title, &panels, out);
    }
    std::fs::write(out, svg(&title, &panels)?)
        .with_context(|| format!("cannot write {}", out.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel() -> SignalPanel {
        SignalPanel {
            signal: "hal/sensors.q_s".into(),
            curves: vec![Curve {
                label: "q_s joint_1".into(),
                points: (0..100)
                    .map(|i| (i as f64 * 1e-3, (i as f64).sin()))
                    .collect(),
            }],
        }
    }

    #[test]
    fn png_text_is_drawn_with_the_embedded_font() {
        let panels = [panel()];
        let (w, h) = size(&panels);
        // The title's row, once with a title and once without: the glyphs
        // are the dark pixels that differ.
        let title_band = |title: &str| {
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            draw(
                BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(),
                title,
                &panels,
            )
            .unwrap();
            rgb[..(w * 30 * 3) as usize]
                .chunks(3)
                .filter(|p| p.iter().all(|&c| c < 128))
                .count()
        };
        assert_eq!(title_band(""), 0, "nothing dark above the panel");
        let dark = title_band("run.mcap");
        assert!(dark > 50, "the title rasterised: {dark} dark pixels");

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.png");
        png("run.mcap", &panels, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR: width and height, big endian, after the chunk's length and type.
        assert_eq!(&bytes[12..16], b"IHDR");
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), w);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), h);
    }

    #[test]
    fn another_extension_is_refused() {
        let e = plot_file(Path::new("x.mcap"), &[], Path::new("x.jpg")).unwrap_err();
        assert!(
            e.to_string().contains("accepted FILE.svg or FILE.png"),
            "{e}"
        );
    }
}
