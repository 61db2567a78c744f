//! The trajectory plot: one panel per signal against time, stacked like the paper's Figure 8, written as SVG
//! (plotters' SVG backend: no font or image library is needed, text stays text). plotters draws on whole pixels,
//! which shows as steps where a signal is nearly flat, so the signals themselves are drawn here as polylines with
//! sub-pixel coordinates, mapped exactly as plotters maps the axes and grid they sit on.

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

/// One panel: a signal, its axis label, and horizontal reference lines (value, label) drawn dashed.
pub struct Panel<'a> {
    pub label: &'a str,
    pub values: &'a [f64],
    pub references: Vec<(f64, String)>,
}

/// The colour of the signal lines and of the reference lines.
const SIGNAL: RGBColor = RGBColor(0x1f, 0x4e, 0x9a);
const REFERENCE: RGBColor = RGBColor(0xc0, 0x39, 0x2b);
const EVENT: RGBColor = RGBColor(0x60, 0x60, 0x60);

/// The range `[lo, hi]` of `values` and `extra`, widened by 5 % (and to a unit span around a constant).
fn padded_range(values: &[f64], extra: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .copied()
        .chain(extra)
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1.0) {
        return (lo - 0.5, hi + 0.5);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Decimals for the tick labels of an axis spanning `span`: ticks are about a tenth of it apart.
fn decimals_for(span: f64) -> usize {
    (1 - span.log10().floor() as i32).clamp(0, 6) as usize
}

/// A tick label with `decimals` decimals, never "-0.00".
fn tick_label(value: f64, decimals: usize) -> String {
    let text = format!("{value:.decimals$}");
    if text.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        text.trim_start_matches('-').to_string()
    } else {
        text
    }
}

/// Writes `panels` against `time` into the SVG file `path`, with a title and a dashed vertical line at each
/// `(time, label)` event (the release of the rod).
pub fn write_svg(
    path: &Path,
    title: &str,
    time: &[f64],
    panels: &[Panel],
    events: &[(f64, &str)],
) -> Result<(), String> {
    let failed = |e: &dyn std::fmt::Display| format!("plotting {}: {e}", path.display());
    let panel_height = 210;
    let height = 50 + panel_height * panels.len() as u32;
    let mut svg = String::new();
    let signals = {
        let mut signals = String::new();
        let root = SVGBackend::with_string(&mut svg, (960, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(&e))?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(|e| failed(&e))?;
        let (t0, t1) = (time.first().copied().unwrap_or(0.0), time.last().copied().unwrap_or(1.0));
        for (k, (area, panel)) in root.split_evenly((panels.len(), 1)).iter().zip(panels).enumerate() {
            let (lo, hi) = padded_range(panel.values, panel.references.iter().map(|r| r.0));
            let decimals = decimals_for(hi - lo);
            let mut chart = ChartBuilder::on(area)
                .margin_left(10)
                .margin_right(30)
                .margin_top(8)
                .x_label_area_size(34)
                .y_label_area_size(70)
                .build_cartesian_2d(t0..t1, lo..hi)
                .map_err(|e| failed(&e))?;
            chart
                .configure_mesh()
                .x_desc("time (s)")
                .y_desc(panel.label)
                .y_label_formatter(&|v| tick_label(*v, decimals))
                .axis_desc_style(("sans-serif", 15))
                .label_style(("sans-serif", 13))
                .light_line_style(RGBColor(0xee, 0xee, 0xee))
                .draw()
                .map_err(|e| failed(&e))?;
            for &(at, label) in events {
                let line = chart
                    .draw_series(DashedLineSeries::new([(at, lo), (at, hi)], 6, 4, EVENT.stroke_width(1)))
                    .map_err(|e| failed(&e))?;
                // The events are the same in every panel: the first panel's legend names them.
                if k == 0 {
                    line.label(label).legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], EVENT.stroke_width(1)));
                }
            }
            for (value, label) in &panel.references {
                chart
                    .draw_series(DashedLineSeries::new([(t0, *value), (t1, *value)], 6, 4, REFERENCE.stroke_width(1)))
                    .map_err(|e| failed(&e))?
                    .label(label.as_str())
                    .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], REFERENCE.stroke_width(1)));
            }
            let corners = (chart.backend_coord(&(t0, lo)), chart.backend_coord(&(t1, hi)));
            signals += &polyline(time, panel.values, ((t0, lo), (t1, hi)), corners);
            if k > 0 && panel.references.is_empty() {
                continue;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(0xbb, 0xbb, 0xbb))
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(|e| failed(&e))?;
        }
        root.present().map_err(|e| failed(&e))?;
        signals
    };
    // The signals go last, over the grid and the dashed lines, as plotters' own series would.
    let end = svg.rfind("</svg>").ok_or_else(|| failed(&"the SVG backend wrote no closing tag"))?;
    svg.insert_str(end, &signals);
    std::fs::write(path, svg).map_err(|e| failed(&e))
}

/// A polyline of `values` against `time`, in pixels to two decimals: the value range `logical` ((t0, lo), (t1,
/// hi)) maps linearly onto the pixel corners `pixels` that plotters gives those two points. Non-finite values
/// break the line.
fn polyline(time: &[f64], values: &[f64], logical: ((f64, f64), (f64, f64)), pixels: ((i32, i32), (i32, i32))) -> String {
    let ((t0, lo), (t1, hi)) = logical;
    let ((x0, y0), (x1, y1)) = pixels;
    let scale = |v: f64, from: f64, to: f64, p0: i32, p1: i32| {
        let fraction = if to == from { 0.5 } else { (v - from) / (to - from) };
        f64::from(p0) + fraction * f64::from(p1 - p0)
    };
    let stroke = format!("#{:02X}{:02X}{:02X}", SIGNAL.0, SIGNAL.1, SIGNAL.2);
    let mut out = String::new();
    let mut points = String::new();
    let mut flush = |points: &mut String| {
        if !points.is_empty() {
            let _ = writeln!(out, r#"<polyline fill="none" stroke="{stroke}" stroke-width="2" stroke-linejoin="round" points="{}"/>"#, points.trim_end());
            points.clear();
        }
    };
    for (&t, &v) in time.iter().zip(values) {
        if !(t.is_finite() && v.is_finite()) {
            flush(&mut points);
            continue;
        }
        let _ = write!(points, "{:.2},{:.2} ", scale(t, t0, t1, x0, x1), scale(v, lo, hi, y0, y1));
    }
    flush(&mut points);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_padded_and_never_empty() {
        assert_eq!(padded_range(&[2.0, 2.0], std::iter::empty()), (1.5, 2.5));
        let (lo, hi) = padded_range(&[0.0, 10.0], [12.0].into_iter());
        assert!((lo + 0.6).abs() < 1e-12 && (hi - 12.6).abs() < 1e-12);
        assert_eq!(padded_range(&[], std::iter::empty()), (-1.0, 1.0));
    }

    #[test]
    fn tick_labels_have_no_negative_zero() {
        assert_eq!(tick_label(-0.0001, 2), "0.00");
        assert_eq!(tick_label(-0.1, 2), "-0.10");
        assert_eq!(decimals_for(15.0), 0);
        assert_eq!(decimals_for(0.7), 2);
    }

    #[test]
    fn signals_are_drawn_with_sub_pixel_coordinates_on_plotters_axes() {
        // The corners map onto plotters' pixels exactly; points between them keep their fraction of a pixel.
        let line = polyline(&[0.0, 0.5, 1.0], &[0.0, 0.001, 1.0], ((0.0, 0.0), (1.0, 1.0)), ((80, 200), (930, 10)));
        assert_eq!(
            line.trim(),
            r##"<polyline fill="none" stroke="#1F4E9A" stroke-width="2" stroke-linejoin="round" points="80.00,200.00 505.00,199.81 930.00,10.00"/>"##
        );
        // A non-finite value breaks the line in two.
        let broken = polyline(&[0.0, 1.0, 2.0, 3.0], &[0.0, f64::NAN, 1.0, 0.0], ((0.0, 0.0), (3.0, 1.0)), ((0, 100), (300, 0)));
        assert_eq!(broken.matches("<polyline").count(), 2, "{broken}");
    }

    #[test]
    fn writes_an_svg_with_every_label() {
        let dir = std::env::temp_dir().join(format!("segway-fmu-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("plot.svg");
        let time: Vec<f64> = (0..=100).map(|i| i as f64 * 0.1).collect();
        let sine: Vec<f64> = time.iter().map(|t| t.sin()).collect();
        let panels = [Panel { label: "sin t", values: &sine, references: vec![(0.5, "half".into())] }];
        write_svg(&path, "a test", &time, &panels, &[(3.0, "release")]).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        for text in ["<svg", "a test", "sin t", "half", "release", "time (s)"] {
            assert!(svg.contains(text), "{text} missing");
        }
        // The signal, one point per sample, before the end of the document; its coordinates are not all whole.
        let points = svg.split(r##"<polyline fill="none" stroke="#1F4E9A""##).nth(1).expect("the signal's polyline");
        let points = &points[points.find("points=\"").unwrap() + 8..];
        let points: Vec<&str> = points[..points.find('"').unwrap()].split(' ').collect();
        assert_eq!(points.len(), time.len());
        assert!(points.iter().any(|p| !p.ends_with(".00")), "{points:?}");
        assert!(svg.trim_end().ends_with("</svg>"));
    }
}
