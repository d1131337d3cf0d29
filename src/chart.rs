//! Line charts as PNG files: a small rasteriser (lines, text in an 8×8
//! bitmap font) so pictures need no system fonts or libraries.

use font8x8::UnicodeFonts;

/// One line of a panel.
pub struct Series {
    /// Legend text.
    pub label: String,
    /// RGB colour.
    pub color: [u8; 3],
    /// (x, y) points in order of x (any order with `markers`).
    pub points: Vec<(f64, f64)>,
    /// Draw each point as a square instead of joining them with lines.
    pub markers: bool,
}

/// One plot: a title, an x-axis label and its lines.
pub struct Panel {
    /// Above the plot.
    pub title: String,
    /// Under the x axis.
    pub x_label: String,
    /// The lines.
    pub series: Vec<Series>,
}

/// Colours for successive series.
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

/// An RGB image.
pub struct Canvas {
    width: usize,
    height: usize,
    pixels: Vec<u8>,
}

impl Canvas {
    /// A white canvas.
    pub fn new(width: usize, height: usize) -> Self {
        Canvas {
            width,
            height,
            pixels: vec![255; width * height * 3],
        }
    }

    fn blend(&mut self, x: i64, y: i64, color: [u8; 3], alpha: f64) {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return;
        }
        let i = (y as usize * self.width + x as usize) * 3;
        for (pixel, &target) in self.pixels[i..i + 3].iter_mut().zip(&color) {
            let old = *pixel as f64;
            *pixel = (old + (target as f64 - old) * alpha.clamp(0.0, 1.0)).round() as u8;
        }
    }

    /// An anti-aliased line of about `width` pixels.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, color: [u8; 3], width: f64) {
        let len = (x1 - x0).hypot(y1 - y0).max(1e-9);
        let steps = (len * 2.0).ceil() as usize + 1;
        let half = width / 2.0;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (cx, cy) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
            let r = half.ceil() as i64 + 1;
            for dy in -r..=r {
                for dx in -r..=r {
                    let px = cx.floor() as i64 + dx;
                    let py = cy.floor() as i64 + dy;
                    let d =
                        ((px as f64 + 0.5 - cx).powi(2) + (py as f64 + 0.5 - cy).powi(2)).sqrt();
                    let coverage = (half + 0.5 - d).clamp(0.0, 1.0);
                    // Stamps overlap along the line, so its core saturates
                    // and only the rim stays partly covered.
                    if coverage > 0.0 {
                        self.blend(px, py, color, coverage * 0.5);
                    }
                }
            }
        }
    }

    /// A filled rectangle.
    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, color: [u8; 3]) {
        for py in y..y + h {
            for px in x..x + w {
                self.blend(px, py, color, 1.0);
            }
        }
    }

    /// Text in the 8×8 font at `scale`, top-left at (x, y).
    pub fn text(&mut self, x: i64, y: i64, text: &str, color: [u8; 3], scale: i64) {
        for (n, c) in text.chars().enumerate() {
            let glyph = font8x8::BASIC_FONTS
                .get(c)
                .or_else(|| font8x8::BASIC_FONTS.get('?'));
            let Some(rows) = glyph else { continue };
            for (row, bits) in rows.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        let px = x + (n as i64 * 8 + col) * scale;
                        let py = y + row as i64 * scale;
                        self.rect(px, py, scale, scale, color);
                    }
                }
            }
        }
    }

    /// Width in pixels of `text` at `scale`.
    pub fn text_width(text: &str, scale: i64) -> i64 {
        text.chars().count() as i64 * 8 * scale
    }

    /// PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>, String> {
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
            writer
                .write_image_data(&self.pixels)
                .map_err(|e| e.to_string())?;
        }
        Ok(out)
    }
}

/// Round tick positions covering [lo, hi].
fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / target as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= target as f64 + 0.5)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + step * 1e-9 {
        out.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        t += step;
    }
    out
}

/// Short tick labels: 1.5M, 250k, 0.25, 1e-4.
pub fn short_number(v: f64) -> String {
    let a = v.abs();
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if a >= 1e6 {
        format!("{}M", trim(format!("{:.2}", v / 1e6)))
    } else if a >= 1e4 {
        format!("{}k", trim(format!("{:.1}", v / 1e3)))
    } else if a == 0.0 || a >= 0.01 {
        trim(format!("{v:.3}"))
    } else {
        format!("{v:.0e}")
    }
}

/// Draws `panels` in a grid of `columns` under a `title`.
pub fn render(title: &str, panels: &[Panel], columns: usize) -> Canvas {
    let (pw, ph) = (520i64, 340i64);
    let columns = columns.max(1) as i64;
    let rows = (panels.len() as i64 + columns - 1) / columns;
    let top = 44;
    let mut canvas = Canvas::new((pw * columns) as usize, (top + ph * rows) as usize);
    // Long titles (many runs) drop to the small font rather than run off.
    let scale = if Canvas::text_width(title, 2) + 32 > pw * columns {
        1
    } else {
        2
    };
    canvas.text(16, 14, title, [20, 20, 20], scale);
    for (i, panel) in panels.iter().enumerate() {
        let ox = (i as i64 % columns) * pw;
        let oy = top + (i as i64 / columns) * ph;
        draw_panel(&mut canvas, panel, ox, oy, pw, ph);
    }
    canvas
}

fn draw_panel(c: &mut Canvas, panel: &Panel, ox: i64, oy: i64, pw: i64, ph: i64) {
    let (left, right, top, bottom) = (ox + 70, ox + pw - 16, oy + 30, oy + ph - 46);
    c.text(ox + 70, oy + 10, &panel.title, [20, 20, 20], 1);
    let points: Vec<(f64, f64)> = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    // Frame.
    for (x0, y0, x1, y1) in [
        (left, top, right, top),
        (left, bottom, right, bottom),
        (left, top, left, bottom),
        (right, top, right, bottom),
    ] {
        c.line(
            x0 as f64,
            y0 as f64,
            x1 as f64,
            y1 as f64,
            [120, 120, 120],
            1.0,
        );
    }
    if points.is_empty() {
        c.text(left + 10, (top + bottom) / 2, "no data", [150, 150, 150], 1);
        return;
    }
    let (mut x_lo, mut x_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut y_lo, mut y_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in &points {
        x_lo = x_lo.min(x);
        x_hi = x_hi.max(x);
        y_lo = y_lo.min(y);
        y_hi = y_hi.max(y);
    }
    if x_hi <= x_lo {
        x_hi = x_lo + 1.0;
    }
    if y_hi <= y_lo {
        y_hi = y_lo + 1.0;
        y_lo -= 1.0;
    }
    let pad = (y_hi - y_lo) * 0.05;
    let (y_lo, y_hi) = (y_lo - pad, y_hi + pad);
    let sx = |x: f64| left as f64 + (x - x_lo) / (x_hi - x_lo) * (right - left) as f64;
    let sy = |y: f64| bottom as f64 - (y - y_lo) / (y_hi - y_lo) * (bottom - top) as f64;
    for t in ticks(y_lo, y_hi, 5) {
        let y = sy(t);
        c.line(left as f64, y, right as f64, y, [232, 232, 232], 1.0);
        let label = short_number(t);
        c.text(
            left - 6 - Canvas::text_width(&label, 1),
            y as i64 - 4,
            &label,
            [60, 60, 60],
            1,
        );
    }
    for t in ticks(x_lo, x_hi, 5) {
        let x = sx(t);
        c.line(
            x,
            bottom as f64,
            x,
            bottom as f64 + 4.0,
            [120, 120, 120],
            1.0,
        );
        let label = short_number(t);
        c.text(
            x as i64 - Canvas::text_width(&label, 1) / 2,
            bottom + 8,
            &label,
            [60, 60, 60],
            1,
        );
    }
    let xl = &panel.x_label;
    c.text(
        (left + right) / 2 - Canvas::text_width(xl, 1) / 2,
        bottom + 24,
        xl,
        [60, 60, 60],
        1,
    );
    for s in &panel.series {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        if !s.markers {
            for w in pts.windows(2) {
                c.line(sx(w[0].0), sy(w[0].1), sx(w[1].0), sy(w[1].1), s.color, 1.6);
            }
        }
        if s.markers {
            for p in &pts {
                c.rect(sx(p.0) as i64 - 3, sy(p.1) as i64 - 3, 7, 7, s.color);
            }
        } else if pts.len() == 1 {
            c.rect(
                sx(pts[0].0) as i64 - 2,
                sy(pts[0].1) as i64 - 2,
                5,
                5,
                s.color,
            );
        }
    }
    // Legend.
    let mut ly = top + 8;
    if panel.series.len() > 1 || panel.series.iter().any(|s| !s.label.is_empty()) {
        for s in &panel.series {
            c.rect(left + 10, ly + 2, 14, 4, s.color);
            c.text(left + 30, ly, &s.label, [40, 40, 40], 1);
            ly += 12;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = ticks(-0.013, 0.041, 5);
        assert!(t.first().unwrap() >= &-0.013 && t.last().unwrap() <= &0.041 && t.len() >= 3);
        assert_eq!(short_number(1_500_000.0), "1.5M");
        assert_eq!(short_number(250_000.0), "250k");
        assert_eq!(short_number(0.25), "0.25");
    }

    #[test]
    fn renders_a_png() {
        let panel = Panel {
            title: "t".into(),
            x_label: "x".into(),
            series: vec![Series {
                label: "a".into(),
                color: PALETTE[0],
                points: (0..50)
                    .map(|i| (i as f64, (i as f64 * 0.2).sin()))
                    .collect(),
                markers: false,
            }],
        };
        let png = render("title", &[panel], 1).to_png().unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
