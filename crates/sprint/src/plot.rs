//! Static figures of the results (SVG and PNG) for papers and reports, drawn with `plotters`:
//! a grid of panels with ticks, gridlines and a time axis, shaded stance phases, one legend for
//! the figure, text in DejaVu Sans (embedded by the `dejavu` crate, so a PNG looks the same on
//! every machine; an SVG names `sans-serif` and the viewer's font draws it). PNGs are RGB,
//! deflate-compressed by the `png` crate. The interactive plots are those of `report.html`
//! ([`crate::html_report`]).

use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::Once;

/// One line: experimental data solid red, simulation dashed blue (the abstract's Fig. 1), or
/// solid in one of [`PALETTE`]'s colours when several simulations share a panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    pub time: Vec<f64>,
    pub values: Vec<f64>,
    pub dashed: bool,
    /// An index into [`PALETTE`] (taken modulo its length), overriding red and blue.
    pub colour: Option<usize>,
}

/// Distinct line colours (matplotlib's tab10, its first eight) for [`Series::coloured`].
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

const EXPERIMENTAL: RGBColor = RGBColor(214, 39, 40);
const SIMULATED: RGBColor = RGBColor(31, 79, 216);
/// Fills of the shaded spans, by the order their labels first appear (right stance, left).
const SPAN_FILLS: [RGBColor; 3] = [
    RGBColor(222, 230, 242),
    RGBColor(245, 233, 210),
    RGBColor(226, 240, 224),
];
const GRID: RGBColor = RGBColor(228, 228, 228);

/// A line's colour and whether it is dashed.
fn style(dashed: bool, colour: Option<usize>) -> (RGBColor, bool) {
    match colour {
        Some(c) => {
            let [r, g, b] = PALETTE[c % PALETTE.len()];
            (RGBColor(r, g, b), dashed)
        }
        None if dashed => (SIMULATED, true),
        None => (EXPERIMENTAL, false),
    }
}

impl Series {
    pub fn solid(label: &str, time: &[f64], values: Vec<f64>) -> Self {
        Series {
            label: label.into(),
            time: time.to_vec(),
            values,
            dashed: false,
            colour: None,
        }
    }
    /// A solid line in `PALETTE[colour]`.
    pub fn coloured(label: &str, time: &[f64], values: Vec<f64>, colour: usize) -> Self {
        Series {
            colour: Some(colour),
            ..Series::solid(label, time, values)
        }
    }
    pub fn dashed(label: &str, time: &[f64], values: Vec<f64>) -> Self {
        Series {
            dashed: true,
            ..Series::solid(label, time, values)
        }
    }
}

/// A time span shaded under every panel's lines (a stance phase), named in the legend.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Span {
    pub label: String,
    pub t0: f64,
    pub t1: f64,
}

/// The spans of `time` over which `force` exceeds `threshold` (each run of consecutive samples
/// above it, from its first sample to its last), labelled `label`.
pub fn spans_above(label: &str, time: &[f64], force: &[f64], threshold: f64) -> Vec<Span> {
    let mut spans = Vec::new();
    let mut start: Option<usize> = None;
    for k in 0..=time.len().min(force.len()) {
        let on = k < time.len().min(force.len()) && force[k] > threshold;
        match (on, start) {
            (true, None) => start = Some(k),
            (false, Some(a)) => {
                spans.push(Span {
                    label: label.into(),
                    t0: time[a],
                    t1: time[k - 1],
                });
                start = None;
            }
            _ => {}
        }
    }
    spans
}

/// A grid of panels, each with a title and its series.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<(String, Vec<Series>)>,
    /// Panels per row (`None`: chosen from the panel count).
    pub columns: Option<usize>,
    /// Spans shaded in every panel (stance phases).
    pub spans: Vec<Span>,
    /// The smallest y-axis span of each panel, in its units (0: none), so that a difference
    /// far below what matters is not stretched over the whole panel.
    pub min_spans: Vec<f64>,
}

/// Errors of drawing or encoding a figure.
#[derive(Debug, thiserror::Error)]
#[error("drawing the figure `{figure}`: {reason}")]
pub struct PlotError {
    pub figure: String,
    pub reason: String,
}

const PANEL_W: u32 = 300;
const PANEL_H: u32 = 200;
const HEADER: u32 = 34;
/// Font sizes below are plotters' (it draws a size-s font about 0.8 s pixels high).
const FONT: &str = "sans-serif";

/// Registers DejaVu Sans as `sans-serif` for plotters' text layout and rasterisation, once per
/// process.
fn register_fonts() {
    static FONTS: Once = Once::new();
    FONTS.call_once(|| {
        // The bytes are a valid TrueType font shipped by the `dejavu` crate; a failure would leave
        // text undrawn, and drawing then reports it as an error.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

fn title_font() -> FontDesc<'static> {
    (FONT, 19).into_font().style(FontStyle::Bold)
}

fn legend_font() -> FontDesc<'static> {
    (FONT, 15).into_font()
}

/// Width of `text` in `font` (pixels; an estimate of 0.6 em a character if the font cannot lay
/// it out).
fn text_width(text: &str, font: FontDesc<'_>) -> u32 {
    register_fonts();
    font.box_size(text)
        .map(|(w, _)| w)
        .unwrap_or_else(|_| (0.6 * font.get_size()) as u32 * text.chars().count() as u32)
}

/// A legend entry's width: its key, its label and the gap before the next entry.
fn legend_entry_width(label: &str) -> u32 {
    30 + text_width(label, legend_font()) + 14
}

/// Panel geometry: (columns, rows).
fn grid(n: usize) -> (usize, usize) {
    let cols = if n <= 3 {
        n.max(1)
    } else {
        4.min(n).max(((n as f64).sqrt()).ceil() as usize)
    };
    (cols, n.div_ceil(cols).max(1))
}

/// Axis limits of a panel: the data's time span, and its value span widened to at least
/// `min_span` about its middle, padded by 5 % (a flat series without a minimum span gets ±1).
fn limits(series: &[Series], min_span: f64) -> (f64, f64, f64, f64) {
    let (mut t0, mut t1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in series {
        for (&t, &v) in s.time.iter().zip(&s.values) {
            if t.is_finite() && v.is_finite() {
                t0 = t0.min(t);
                t1 = t1.max(t);
                y0 = y0.min(v);
                y1 = y1.max(v);
            }
        }
    }
    if !(t0.is_finite() && t1 > t0) {
        let c = if t0.is_finite() { t0 } else { 0.0 };
        (t0, t1) = (c, c + 1.0);
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 0.0);
    }
    let want = if min_span > 0.0 {
        min_span
    } else if y1 > y0 {
        0.0
    } else {
        2.0
    };
    if y1 - y0 < want {
        let c = 0.5 * (y0 + y1);
        (y0, y1) = (c - 0.5 * want, c + 0.5 * want);
    }
    let pad = 0.05 * (y1 - y0);
    (t0, t1, y0 - pad, y1 + pad)
}

/// A legend entry: a line (colour, dashed) or a shaded span.
#[derive(Clone, Debug, PartialEq)]
enum Key {
    Line(RGBColor, bool),
    Fill(RGBColor),
}

impl Figure {
    pub fn new(title: &str, panels: Vec<(String, Vec<Series>)>) -> Self {
        Figure {
            title: title.into(),
            panels,
            columns: None,
            spans: Vec::new(),
            min_spans: Vec::new(),
        }
    }

    /// The same figure with `columns` panels per row.
    pub fn with_columns(self, columns: usize) -> Self {
        Figure {
            columns: Some(columns.max(1)),
            ..self
        }
    }

    /// The same figure with `spans` shaded in every panel.
    pub fn with_spans(self, spans: Vec<Span>) -> Self {
        Figure { spans, ..self }
    }

    /// The same figure with each panel's smallest y span given by its title.
    pub fn with_min_spans(self, span_of: impl Fn(&str) -> f64) -> Self {
        let min_spans = self.panels.iter().map(|(t, _)| span_of(t)).collect();
        Figure { min_spans, ..self }
    }

    /// (width, height, columns) in pixels.
    fn size(&self) -> (u32, u32, usize) {
        let (cols, rows) = match self.columns {
            Some(c) => (c, self.panels.len().div_ceil(c).max(1)),
            None => grid(self.panels.len()),
        };
        let width = cols as u32 * PANEL_W;
        (
            width,
            HEADER + self.legend_drop(width) + rows as u32 * PANEL_H,
            cols,
        )
    }

    /// Legend entries in order of first appearance: the spans, then the series.
    fn legend(&self) -> Vec<(String, Key)> {
        let mut legend: Vec<(String, Key)> = Vec::new();
        for (label, fill) in self.span_fills() {
            legend.push((label, Key::Fill(fill)));
        }
        for ser in self.panels.iter().flat_map(|(_, series)| series) {
            if !legend.iter().any(|(l, _)| *l == ser.label) {
                let (c, d) = style(ser.dashed, ser.colour);
                legend.push((ser.label.clone(), Key::Line(c, d)));
            }
        }
        legend
    }

    /// Each distinct span label with its fill.
    fn span_fills(&self) -> Vec<(String, RGBColor)> {
        let mut fills: Vec<(String, RGBColor)> = Vec::new();
        for s in &self.spans {
            if !fills.iter().any(|(l, _)| *l == s.label) {
                let fill = SPAN_FILLS[fills.len() % SPAN_FILLS.len()];
                fills.push((s.label.clone(), fill));
            }
        }
        fills
    }

    /// Legend width: each entry's key (30 pixels) and label, measured in its font, and a gap.
    fn legend_width(&self) -> u32 {
        self.legend()
            .iter()
            .map(|(l, _)| legend_entry_width(l))
            .sum()
    }

    /// Extra header height when the legend does not fit beside the title (it then goes under it).
    fn legend_drop(&self, width: u32) -> u32 {
        let title = text_width(&self.title, title_font()) + 20;
        if title + self.legend_width() + 10 > width {
            20
        } else {
            0
        }
    }

    /// Draws the figure on `root`.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (width, _, cols) = self.size();
        root.fill(&WHITE)?;
        let drop = self.legend_drop(width);
        root.draw(&Text::new(self.title.clone(), (10, 9), title_font()))?;
        let mut lx = width as i32 - 10 - self.legend_width() as i32;
        let ly = 17 + drop as i32;
        for (label, key) in self.legend() {
            match key {
                Key::Line(colour, dashed) => {
                    let st = colour.stroke_width(2);
                    if dashed {
                        root.draw(&PathElement::new(vec![(lx, ly), (lx + 9, ly)], st))?;
                        root.draw(&PathElement::new(vec![(lx + 15, ly), (lx + 24, ly)], st))?;
                    } else {
                        root.draw(&PathElement::new(vec![(lx, ly), (lx + 24, ly)], st))?;
                    }
                }
                Key::Fill(fill) => {
                    root.draw(&Rectangle::new(
                        [(lx, ly - 6), (lx + 24, ly + 6)],
                        fill.filled(),
                    ))?;
                }
            }
            root.draw(&Text::new(label.clone(), (lx + 30, ly - 7), legend_font()))?;
            lx += legend_entry_width(&label) as i32;
        }
        let body = root.margin(HEADER + drop, 0, 0, 0);
        let rows = self.panels.len().div_ceil(cols).max(1);
        let areas = body.split_evenly((rows, cols));
        let fills = self.span_fills();
        for (k, (title, series)) in self.panels.iter().enumerate() {
            let min_span = self.min_spans.get(k).copied().unwrap_or(0.0);
            let (t0, t1, y0, y1) = limits(series, min_span);
            let mut chart = ChartBuilder::on(&areas[k])
                .caption(title, (FONT, 16))
                .margin(6)
                .margin_right(12)
                .x_label_area_size(30)
                .y_label_area_size(52)
                .build_cartesian_2d(t0..t1, y0..y1)?;
            chart
                .configure_mesh()
                .light_line_style(GRID.mix(0.0))
                .bold_line_style(GRID)
                .x_labels(5)
                .y_labels(5)
                .x_desc("time (s)")
                .label_style((FONT, 12))
                .axis_desc_style((FONT, 12))
                .draw()?;
            for s in &self.spans {
                let fill = fills
                    .iter()
                    .find(|(l, _)| *l == s.label)
                    .map_or(SPAN_FILLS[0], |(_, f)| *f);
                let (a, b) = (s.t0.max(t0), s.t1.min(t1));
                if b > a {
                    chart.draw_series(std::iter::once(Rectangle::new(
                        [(a, y0), (b, y1)],
                        fill.mix(0.7).filled(),
                    )))?;
                }
            }
            if y0 < 0.0 && y1 > 0.0 {
                chart.draw_series(LineSeries::new(
                    [(t0, 0.0), (t1, 0.0)],
                    RGBColor(170, 170, 170).stroke_width(1),
                ))?;
            }
            for ser in series {
                let (colour, dashed) = style(ser.dashed, ser.colour);
                let pts: Vec<(f64, f64)> = ser
                    .time
                    .iter()
                    .zip(&ser.values)
                    .filter(|(t, v)| t.is_finite() && v.is_finite())
                    .map(|(&t, &v)| (t, v))
                    .collect();
                let st = colour.stroke_width(2);
                if dashed {
                    chart.draw_series(DashedLineSeries::new(pts, 6, 4, st))?;
                } else {
                    chart.draw_series(LineSeries::new(pts, st))?;
                }
            }
        }
        root.present()
    }

    fn error(&self, reason: impl std::fmt::Display) -> PlotError {
        PlotError {
            figure: self.title.clone(),
            reason: reason.to_string(),
        }
    }

    /// The figure as SVG text.
    pub fn to_svg(&self) -> Result<String, PlotError> {
        register_fonts();
        let (w, h, _) = self.size();
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            self.draw(&root).map_err(|e| self.error(e))?;
        }
        Ok(svg)
    }

    /// The figure as a PNG file (8-bit RGB, deflate).
    pub fn to_png(&self) -> Result<Vec<u8>, PlotError> {
        register_fonts();
        let (w, h, _) = self.size();
        let mut rgb = vec![255u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            self.draw(&root).map_err(|e| self.error(e))?;
        }
        encode_png_rgb(w, h, &rgb).map_err(|e| self.error(e))
    }
}

/// An 8-bit RGB image as PNG bytes (deflate, adaptive filtering).
pub fn encode_png_rgb(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::High);
    encoder.set_filter(png::Filter::Adaptive);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(png: &[u8]) -> (png::OutputInfo, Vec<u8>) {
        let mut reader = png::Decoder::new(std::io::Cursor::new(png))
            .read_info()
            .unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut pixels).unwrap();
        pixels.truncate(info.buffer_size());
        (info, pixels)
    }

    fn count(pixels: &[u8], rgb: RGBColor) -> usize {
        pixels
            .chunks_exact(3)
            .filter(|p| p[0] == rgb.0 && p[1] == rgb.1 && p[2] == rgb.2)
            .count()
    }

    fn one_panel(series: Vec<Series>) -> Figure {
        Figure::new("t", vec![("p".into(), series)])
    }

    #[test]
    fn png_has_the_figures_size_and_draws_each_series_in_its_colour() {
        let t = [0.0, 0.5, 1.0];
        let fig = one_panel(vec![Series::solid("measured", &t, vec![0.0, 1.0, 0.5])]);
        let png = fig.to_png().unwrap();
        assert_eq!(&png[..8], &[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a]);
        let (info, pixels) = decode(&png);
        assert_eq!((info.width, info.height), (PANEL_W, HEADER + PANEL_H));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert!(count(&pixels, EXPERIMENTAL) > 100, "no red line");
        assert_eq!(count(&pixels, SIMULATED), 0);
        let both = one_panel(vec![
            Series::solid("measured", &t, vec![0.0, 1.0, 0.5]),
            Series::dashed("simulated", &t, vec![0.5, 0.0, 1.0]),
        ]);
        let (_, pixels) = decode(&both.to_png().unwrap());
        assert!(count(&pixels, SIMULATED) > 50, "no blue line");
    }

    /// Text is rasterised from the embedded font: a figure whose title and labels are longer
    /// has more dark pixels in its header, where nothing else is drawn.
    #[test]
    fn png_text_is_drawn_with_the_embedded_font() {
        let dark_in_header = |title: &str| {
            let fig = Figure::new(title, vec![("p".into(), vec![])]);
            let (info, pixels) = decode(&fig.to_png().unwrap());
            pixels[..(info.width * 30 * 3) as usize]
                .chunks_exact(3)
                .filter(|p| p.iter().all(|&c| c < 100))
                .count()
        };
        let (short, long) = (dark_in_header("a"), dark_in_header("abcdefgh"));
        assert!(short > 10, "the title draws no glyph: {short}");
        assert!(long > 4 * short, "{long} against {short}");
    }

    #[test]
    fn svg_has_paths_text_and_a_closing_tag() {
        let t = [0.0, 1.0];
        let fig = one_panel(vec![Series::dashed("simulated", &t, vec![0.0, 1.0])]);
        let svg = fig.to_svg().unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(
            svg.contains("<polyline") || svg.contains("<path"),
            "no line"
        );
        assert!(
            svg.contains("\nsimulated\n") && svg.contains("\ntime (s)\n"),
            "no text"
        );
    }

    #[test]
    fn spans_above_a_threshold_are_the_runs_of_samples_above_it() {
        let t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5];
        let f = [30.0, 25.0, 5.0, 10.0, 50.0, 60.0];
        let spans = spans_above("r", &t, &f, 20.0);
        assert_eq!(spans.len(), 2);
        assert_eq!((spans[0].t0, spans[0].t1), (0.0, 0.1));
        assert_eq!((spans[1].t0, spans[1].t1), (0.4, 0.5));
        assert!(spans_above("r", &t, &f, 100.0).is_empty());
    }

    /// A difference far below the panel's minimum span stays small on the axis, and spans are
    /// shaded in their fill.
    #[test]
    fn minimum_spans_and_shaded_spans() {
        let (_, _, y0, y1) = limits(
            &[Series::solid("a", &[0.0, 1.0], vec![90.0, 90.0 + 1e-8])],
            2.0,
        );
        assert!((y1 - y0 - 2.2).abs() < 1e-9 && (0.5 * (y0 + y1) - 90.0).abs() < 1e-6);
        let (_, _, y0, y1) = limits(&[Series::solid("a", &[0.0, 1.0], vec![0.0, 10.0])], 2.0);
        assert!((y0 + 0.5).abs() < 1e-12 && (y1 - 10.5).abs() < 1e-12);
        let fig =
            one_panel(vec![Series::solid("a", &[0.0, 1.0], vec![0.0, 1.0])]).with_spans(vec![
                Span {
                    label: "right stance".into(),
                    t0: 0.2,
                    t1: 0.6,
                },
            ]);
        let (_, pixels) = decode(&fig.to_png().unwrap());
        // Drawn at 70 % over white.
        let RGBColor(r, g, b) = SPAN_FILLS[0];
        let want = [r, g, b].map(|c| (f64::from(c) * 0.7 + 255.0 * 0.3).round() as i32);
        let shaded = pixels
            .chunks_exact(3)
            .filter(|p| (0..3).all(|i| (i32::from(p[i]) - want[i]).abs() <= 1))
            .count();
        assert!(
            shaded > 2000,
            "the stance span is not shaded: {shaded} pixels"
        );
    }
}
