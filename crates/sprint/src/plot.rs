//! Line plots of the results, written by hand: SVG (polylines, axes, labels) and PNG (the same
//! panels rasterised into an indexed-colour image, deflate-compressed by the `png` crate;
//! titles, tick labels and legend drawn with the 8×8 glyphs of `font8x8`). The interactive
//! plots are those of `report.html` ([`crate::html_report`]).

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

/// The PNG palette's first entries: white, black, grey, red, blue; [`PALETTE`] follows.
const PNG_FIXED: usize = 5;

/// A line's style: SVG colour, PNG palette index, dashed.
fn style(dashed: bool, colour: Option<usize>) -> (String, u8, bool) {
    match colour {
        Some(c) => {
            let [r, g, b] = PALETTE[c % PALETTE.len()];
            (
                format!("#{r:02x}{g:02x}{b:02x}"),
                (PNG_FIXED + c % PALETTE.len()) as u8,
                dashed,
            )
        }
        None if dashed => ("#1f4fd8".into(), 4, true),
        None => ("#d62728".into(), 3, false),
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

/// A grid of panels, each with a title and its series.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<(String, Vec<Series>)>,
    /// Panels per row (`None`: chosen from the panel count).
    pub columns: Option<usize>,
}

const PANEL_W: f64 = 260.0;
const PANEL_H: f64 = 170.0;
const MARGIN_L: f64 = 56.0;
const MARGIN_B: f64 = 28.0;
const MARGIN_T: f64 = 22.0;
const MARGIN_R: f64 = 12.0;
const HEADER: f64 = 34.0;

/// Panel geometry: (columns, rows).
fn grid(n: usize) -> (usize, usize) {
    let cols = if n <= 3 {
        n.max(1)
    } else {
        4.min(n).max(((n as f64).sqrt()).ceil() as usize)
    };
    (cols, n.div_ceil(cols).max(1))
}

/// Data limits of a panel with 5 % padding (a flat series gets ±1).
fn limits(series: &[Series]) -> (f64, f64, f64, f64) {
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
    if t1.is_nan() || t0.is_nan() || t1 <= t0 {
        t1 = t0 + 1.0;
    }
    if !t0.is_finite() {
        (t0, t1) = (0.0, 1.0);
    }
    if y1.is_nan() || y0.is_nan() || y1 <= y0 {
        let c = if y0.is_finite() { y0 } else { 0.0 };
        (y0, y1) = (c - 1.0, c + 1.0);
    }
    let pad = 0.05 * (y1 - y0);
    (t0, t1, y0 - pad, y1 + pad)
}

impl Figure {
    pub fn new(title: &str, panels: Vec<(String, Vec<Series>)>) -> Self {
        Figure {
            title: title.into(),
            panels,
            columns: None,
        }
    }

    /// The same figure with `columns` panels per row.
    pub fn with_columns(self, columns: usize) -> Self {
        Figure {
            columns: Some(columns.max(1)),
            ..self
        }
    }

    fn size(&self) -> (f64, f64, usize) {
        let (cols, rows) = match self.columns {
            Some(c) => (c, self.panels.len().div_ceil(c).max(1)),
            None => grid(self.panels.len()),
        };
        let width = cols as f64 * PANEL_W;
        (width, self.header(width) + rows as f64 * PANEL_H, cols)
    }

    /// Extra height of the legend row: 0 when the legend fits beside the title, else one more
    /// line (the legend then goes under the title).
    fn legend_drop(&self, width: f64) -> f64 {
        let legend: f64 = self
            .legend()
            .iter()
            .map(|(l, _, _)| 8.0 * l.chars().count() as f64 + 40.0)
            .sum();
        let title = 9.0 * self.title.chars().count() as f64 + 20.0;
        if title + legend + 10.0 > width {
            20.0
        } else {
            0.0
        }
    }

    fn header(&self, width: f64) -> f64 {
        HEADER + self.legend_drop(width)
    }

    /// Plot-area rectangle of panel `k`: (x, y, width, height) in pixels.
    fn area(&self, k: usize) -> (f64, f64, f64, f64) {
        let (_, _, cols) = self.size();
        let (c, r) = ((k % cols) as f64, (k / cols) as f64);
        (
            c * PANEL_W + MARGIN_L,
            self.header(self.size().0) + r * PANEL_H + MARGIN_T,
            PANEL_W - MARGIN_L - MARGIN_R,
            PANEL_H - MARGIN_T - MARGIN_B,
        )
    }

    /// Pixel polyline of a series in panel `k`.
    fn points(&self, k: usize, s: &Series, lim: (f64, f64, f64, f64)) -> Vec<(f64, f64)> {
        let (x, y, w, h) = self.area(k);
        let (t0, t1, y0, y1) = lim;
        s.time
            .iter()
            .zip(&s.values)
            .filter(|(t, v)| t.is_finite() && v.is_finite())
            .map(|(&t, &v)| {
                (
                    x + (t - t0) / (t1 - t0) * w,
                    y + h - (v - y0) / (y1 - y0) * h,
                )
            })
            .collect()
    }

    /// Legend entries (label, dashed, colour) in order of first appearance over the panels.
    fn legend(&self) -> Vec<(String, bool, Option<usize>)> {
        let mut legend: Vec<(String, bool, Option<usize>)> = Vec::new();
        for ser in self.panels.iter().flat_map(|(_, series)| series) {
            if !legend.iter().any(|(l, _, _)| *l == ser.label) {
                legend.push((ser.label.clone(), ser.dashed, ser.colour));
            }
        }
        legend
    }

    /// The figure as SVG text.
    pub fn to_svg(&self) -> String {
        let (width, height, _) = self.size();
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" \
             viewBox=\"0 0 {width} {height}\" font-family=\"sans-serif\">\n\
             <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
             <text x=\"10\" y=\"22\" font-size=\"16\">{}</text>\n",
            escape(&self.title)
        );
        for (k, (title, series)) in self.panels.iter().enumerate() {
            let (x, y, w, h) = self.area(k);
            let lim = limits(series);
            s.push_str(&format!(
                "<rect x=\"{x}\" y=\"{y}\" width=\"{w}\" height=\"{h}\" fill=\"none\" stroke=\"black\"/>\n\
                 <text x=\"{}\" y=\"{}\" font-size=\"11\" text-anchor=\"middle\">{}</text>\n\
                 <text x=\"{}\" y=\"{}\" font-size=\"9\" text-anchor=\"end\">{}</text>\n\
                 <text x=\"{}\" y=\"{}\" font-size=\"9\" text-anchor=\"end\">{}</text>\n\
                 <text x=\"{x}\" y=\"{}\" font-size=\"9\">{}</text>\n\
                 <text x=\"{}\" y=\"{}\" font-size=\"9\" text-anchor=\"end\">{} s</text>\n",
                x + w / 2.0,
                y - 6.0,
                escape(title),
                x - 3.0,
                y + 8.0,
                tick(lim.3),
                x - 3.0,
                y + h,
                tick(lim.2),
                y + h + 12.0,
                tick(lim.0),
                x + w,
                y + h + 12.0,
                tick(lim.1),
            ));
            if lim.2 < 0.0 && lim.3 > 0.0 {
                let zy = y + h - (0.0 - lim.2) / (lim.3 - lim.2) * h;
                s.push_str(&format!(
                    "<line x1=\"{x}\" y1=\"{zy}\" x2=\"{}\" y2=\"{zy}\" stroke=\"#bbbbbb\"/>\n",
                    x + w
                ));
            }
            for ser in series {
                let pts: Vec<String> = self
                    .points(k, ser, lim)
                    .iter()
                    .map(|(px, py)| format!("{px:.1},{py:.1}"))
                    .collect();
                let (colour, _, dashed) = style(ser.dashed, ser.colour);
                let dash = if dashed {
                    " stroke-dasharray=\"5,3\""
                } else {
                    ""
                };
                s.push_str(&format!(
                    "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"{dash} points=\"{}\"/>\n",
                    pts.join(" ")
                ));
            }
        }
        let mut lx = width - 10.0;
        let drop = self.legend_drop(width);
        for (label, dashed, colour) in self.legend().iter().rev() {
            let (colour, _, dashed) = style(*dashed, *colour);
            let dash = if dashed {
                " stroke-dasharray=\"5,3\""
            } else {
                ""
            };
            lx -= 8.0 * label.len() as f64 + 40.0;
            s.push_str(&format!(
                "<line x1=\"{lx}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{colour}\" stroke-width=\"2\"{dash}/>\
                 <text x=\"{}\" y=\"{}\" font-size=\"12\">{}</text>\n",
                18.0 + drop,
                lx + 25.0,
                18.0 + drop,
                lx + 30.0,
                22.0 + drop,
                escape(label)
            ));
        }
        s.push_str("</svg>\n");
        s
    }

    /// The figure as a PNG file (indexed colour: white, black, grey, red, blue, then
    /// [`PALETTE`]; deflate).
    pub fn to_png(&self) -> Result<Vec<u8>, png::EncodingError> {
        let (width, height, _) = self.size();
        let (w, h) = (width as usize, height as usize);
        let mut img = Canvas {
            w,
            h,
            pixels: vec![0u8; w * h],
        };
        img.text(10.0, 8.0, &self.title, 1, Anchor::Start);
        for (k, (title, series)) in self.panels.iter().enumerate() {
            let (x, y, pw, ph) = self.area(k);
            let lim = limits(series);
            if lim.2 < 0.0 && lim.3 > 0.0 {
                let zy = y + ph - (0.0 - lim.2) / (lim.3 - lim.2) * ph;
                img.line((x, zy), (x + pw, zy), 2, false);
            }
            for (a, b) in [
                ((x, y), (x + pw, y)),
                ((x + pw, y), (x + pw, y + ph)),
                ((x + pw, y + ph), (x, y + ph)),
                ((x, y + ph), (x, y)),
            ] {
                img.line(a, b, 1, false);
            }
            img.text(x + pw / 2.0, y - 12.0, title, 1, Anchor::Middle);
            img.text(x - 3.0, y, &tick(lim.3), 1, Anchor::End);
            img.text(x - 3.0, y + ph - 8.0, &tick(lim.2), 1, Anchor::End);
            img.text(x, y + ph + 4.0, &tick(lim.0), 1, Anchor::Start);
            img.text(
                x + pw,
                y + ph + 4.0,
                &format!("{} s", tick(lim.1)),
                1,
                Anchor::End,
            );
            for ser in series {
                let (_, colour, dashed) = style(ser.dashed, ser.colour);
                for seg in self.points(k, ser, lim).windows(2) {
                    img.line(seg[0], seg[1], colour, dashed);
                }
            }
        }
        let mut lx = width - 10.0;
        let drop = self.legend_drop(width);
        for (label, dashed, colour) in self.legend().iter().rev() {
            lx -= GLYPH_ADVANCE * label.chars().count() as f64 + 40.0;
            let (_, colour, dashed) = style(*dashed, *colour);
            for dy in [-0.5, 0.5] {
                let y = 18.0 + drop + dy;
                img.line((lx, y), (lx + 25.0, y), colour, dashed);
            }
            img.text(lx + 30.0, 14.0 + drop, label, 1, Anchor::Start);
        }
        let mut palette = vec![
            255, 255, 255, 0, 0, 0, 187, 187, 187, 214, 39, 40, 31, 79, 216,
        ];
        palette.extend(PALETTE.iter().flatten());
        encode_png_indexed(w, h, &img.pixels, &palette)
    }
}

fn tick(v: f64) -> String {
    if v.abs() >= 1000.0 || (v != 0.0 && v.abs() < 0.01) {
        format!("{v:.2e}")
    } else {
        format!("{v:.2}")
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

struct Canvas {
    w: usize,
    h: usize,
    pixels: Vec<u8>,
}

/// Horizontal placement of a text relative to its x.
#[derive(Clone, Copy)]
enum Anchor {
    Start,
    Middle,
    End,
}

/// Pixels from one glyph to the next (the 8×8 glyphs leave their eighth column blank).
const GLYPH_ADVANCE: f64 = 7.0;

impl Canvas {
    fn set(&mut self, x: i64, y: i64, colour: u8) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            self.pixels[y as usize * self.w + x as usize] = colour;
        }
    }

    /// `text` with its glyphs' top edge at `top`; characters without a glyph drawn as `?`.
    fn text(&mut self, x: f64, top: f64, text: &str, colour: u8, anchor: Anchor) {
        use font8x8::UnicodeFonts;
        let width = GLYPH_ADVANCE * text.chars().count() as f64;
        let left = match anchor {
            Anchor::Start => x,
            Anchor::Middle => x - width / 2.0,
            Anchor::End => x - width,
        };
        for (i, c) in text.chars().enumerate() {
            let glyph = font8x8::BASIC_FONTS
                .get(c)
                .or_else(|| font8x8::LATIN_FONTS.get(c))
                .or_else(|| font8x8::GREEK_FONTS.get(c))
                .or_else(|| font8x8::BASIC_FONTS.get('?'))
                .unwrap_or([0; 8]);
            let gx = (left + GLYPH_ADVANCE * i as f64).round() as i64;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        self.set(gx + col, top.round() as i64 + row as i64, colour);
                    }
                }
            }
        }
    }

    /// A line by uniform sampling (half-pixel steps), dashed as 5-on 3-off pixels.
    fn line(&mut self, a: (f64, f64), b: (f64, f64), colour: u8, dashed: bool) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let steps = (2.0 * len).ceil().max(1.0) as usize;
        for i in 0..=steps {
            let s = i as f64 / steps as f64;
            if dashed && ((s * len) as usize) % 8 >= 5 {
                continue;
            }
            let (x, y) = (a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1));
            self.set(x.round() as i64, y.round() as i64, colour);
        }
    }
}

/// PNG (colour type 3, 8 bits per pixel), deflate-compressed by the `png` crate.
pub fn encode_png_indexed(
    w: usize,
    h: usize,
    pixels: &[u8],
    palette: &[u8],
) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w as u32, h as u32);
    encoder.set_color(png::ColorType::Indexed);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_palette(palette.to_vec());
    encoder.set_compression(png::Compression::High);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(pixels)?;
    writer.finish()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_has_signature_header_and_sizes() {
        let fig = Figure::new(
            "t",
            vec![(
                "p".into(),
                vec![Series::solid("a", &[0.0, 1.0], vec![0.0, 1.0])],
            )],
        );
        let png = fig.to_png().unwrap();
        assert_eq!(&png[..8], &[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a]);
        assert_eq!(&png[12..16], b"IHDR");
        let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
        assert_eq!(w as f64, PANEL_W);
        // Decoded, it has the figure's size and draws in the palette's red (index 3).
        let mut reader = png::Decoder::new(std::io::Cursor::new(&png))
            .read_info()
            .unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!(info.width as f64, PANEL_W);
        assert_eq!(info.color_type, png::ColorType::Indexed);
        assert!(pixels[..info.buffer_size()].contains(&3), "no red pixel");
        let svg = fig.to_svg();
        assert!(svg.contains("<polyline") && svg.ends_with("</svg>\n"));
    }

    /// Text is drawn glyph by glyph: "T" sets exactly the pixels of its 8×8 glyph (the top bar
    /// and the stem), at the anchored position.
    #[test]
    fn png_text_draws_the_glyphs_where_anchored() {
        use font8x8::UnicodeFonts;
        let mut c = Canvas {
            w: 40,
            h: 10,
            pixels: vec![0; 400],
        };
        c.text(30.0, 1.0, "T", 1, Anchor::End);
        let glyph = font8x8::BASIC_FONTS.get('T').unwrap();
        let lit: u32 = glyph.iter().map(|b| b.count_ones()).sum();
        assert_eq!(c.pixels.iter().filter(|&&p| p == 1).count() as u32, lit);
        // The glyph's cell starts at 30 − 7 = 23; its top bar is on row 1.
        let row1: Vec<usize> = (0..40).filter(|&x| c.pixels[40 + x] == 1).collect();
        assert!(!row1.is_empty() && row1.iter().all(|&x| (23..31).contains(&x)));
        assert!(c.pixels[..40].iter().all(|&p| p == 0));
    }
}
