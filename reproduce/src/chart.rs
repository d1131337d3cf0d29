//! Every figure nudge draws: panels of lines or markers on real axes
//! (linear or logarithmic x), laid out in a grid under one title, as PNG
//! (for REPORT.md) or SVG, drawn by `plotters`. Text is set in DejaVu Sans,
//! embedded in the binary, so a fresh machine needs no system fonts.

use std::ops::Range;
use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{ReproduceError, figure, io};

/// One line (or set of markers) of a panel.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// RGB colour.
    pub color: [u8; 3],
    /// (x, y) points in order of x (any order with `markers`).
    pub points: Vec<(f64, f64)>,
    /// Draw each point as a dot instead of joining them with a line.
    pub markers: bool,
}

/// How the x axis maps values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Scale {
    /// Evenly spaced values.
    #[default]
    Linear,
    /// Evenly spaced powers of ten (values must be > 0).
    Log,
}

/// One plot: a title, axis labels and its series.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    /// Above the plot.
    pub title: String,
    /// Under the x axis.
    pub x_label: String,
    /// Beside the y axis (empty: none).
    pub y_label: String,
    /// The x axis' scale.
    pub x_scale: Scale,
    /// Fixed axis ranges (x, y) instead of ranges fitted to the data.
    pub ranges: Option<(Range<f64>, Range<f64>)>,
    /// The lines.
    pub series: Vec<Series>,
    /// Drawn instead of the lines when set: a grid of coloured cells.
    pub heatmap: Option<Heatmap>,
}

/// A grid of cells, each coloured by its value from white (0) to dark
/// blue (`max`), with the value written in it; a missing value is grey.
#[derive(Clone, Debug, Default)]
pub struct Heatmap {
    /// Left of each row.
    pub row_labels: Vec<String>,
    /// Above each column.
    pub column_labels: Vec<String>,
    /// Row by row, one value per column.
    pub values: Vec<Vec<Option<f64>>>,
    /// The value drawn darkest.
    pub max: f64,
}

/// A figure: a title over a grid of panels.
#[derive(Clone, Debug, Default)]
pub struct Figure {
    /// Over the whole figure.
    pub title: String,
    /// Row by row.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub columns: usize,
}

/// Colours for successive series (matplotlib's tab10).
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

/// Where a budget sits on a log ε axis: one doubling past the largest
/// bounded ε of `budgets` stands for "unbounded".
pub fn unbounded_position(budgets: &[nudge_core::Budget]) -> f64 {
    budgets
        .iter()
        .filter(|b| b.is_bounded())
        .map(|b| b.epsilon() as f64)
        .fold(0.0, f64::max)
        .max(0.5)
        * 2.0
}

/// A budget's x on that axis.
pub fn budget_x(budget: &nudge_core::Budget, unbounded_at: f64) -> f64 {
    if budget.is_bounded() {
        budget.epsilon() as f64
    } else {
        unbounded_at
    }
}

/// A panel of attack success against ε on a log axis; `unbounded_at` is
/// where unbounded δ is drawn (see [`unbounded_position`]).
pub fn budget_panel(title: &str, norm: &str, series: Vec<Series>, unbounded_at: f64) -> Panel {
    Panel {
        title: format!("{title}; the last point (ε = {unbounded_at}) is unbounded δ"),
        x_label: format!("ε, the {norm} bound on δ (log scale)"),
        y_label: "adversarial goals per episode".into(),
        x_scale: Scale::Log,
        series,
        ..Panel::default()
    }
}

/// Size of one panel in pixels.
const PANEL: (u32, u32) = (640, 420);
/// Height of the figure's title band.
const TITLE_BAND: u32 = 44;
/// The embedded font's family name.
const FONT: &str = "sans-serif";

/// Registers the embedded font once per process (plotters looks fonts up
/// by family name).
fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a well-formed TrueType file compiled in; plotters
        // refuses only malformed ones, and then text is simply not drawn.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

impl Figure {
    /// A figure of `panels`, `columns` to a row.
    pub fn new(title: impl Into<String>, panels: Vec<Panel>, columns: usize) -> Self {
        Figure {
            title: title.into(),
            panels,
            columns,
        }
    }

    /// Pixel size of the whole figure.
    pub fn size(&self) -> (u32, u32) {
        let columns = self.columns.clamp(1, self.panels.len().max(1)) as u32;
        let rows = self.panels.len().div_ceil(columns as usize).max(1) as u32;
        (PANEL.0 * columns, PANEL.1 * rows + TITLE_BAND)
    }

    /// The figure as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>, ReproduceError> {
        let (w, h) = self.size();
        let mut rgb = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(figure)?;
        }
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, w, h);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(figure)?;
            writer.write_image_data(&rgb).map_err(figure)?;
        }
        Ok(out)
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> Result<String, ReproduceError> {
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, self.size()).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(figure)?;
        }
        Ok(text)
    }

    /// Writes the figure to `path`: SVG for a `.svg` name, PNG otherwise.
    pub fn save(&self, path: &Path) -> Result<(), ReproduceError> {
        let bytes = match path.extension().and_then(|e| e.to_str()) {
            Some("svg") => self.to_svg()?.into_bytes(),
            _ => self.to_png()?,
        };
        std::fs::write(path, bytes).map_err(io(format!("cannot write {}", path.display())))?;
        Ok(())
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), ReproduceError> {
        register_font();
        root.fill(&WHITE).map_err(figure)?;
        let (top, body) = root.split_vertically(TITLE_BAND);
        let (w, _) = top.dim_in_pixel();
        let title = fit(&self.title, 18, w);
        top.draw(&Text::new(
            title,
            (w as i32 / 2, TITLE_BAND as i32 / 2),
            (FONT, 18)
                .into_font()
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Center)),
        ))
        .map_err(figure)?;
        let columns = self.columns.clamp(1, self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(columns).max(1);
        for (panel, area) in self.panels.iter().zip(body.split_evenly((rows, columns))) {
            draw_panel(&area, panel)?;
        }
        Ok(())
    }
}

/// `text` cut with an ellipsis to what fits in `width` pixels at `size`
/// (DejaVu Sans averages under 0.5 em a character).
fn fit(text: &str, size: u32, width: u32) -> String {
    let fits = ((width as f64 - 16.0) / (size as f64 * 0.5)).max(4.0) as usize;
    if text.chars().count() <= fits {
        text.to_string()
    } else {
        let mut cut: String = text.chars().take(fits - 1).collect();
        cut.push('…');
        cut
    }
}

/// The data's range on each axis, padded, with room for the legend.
fn data_ranges(panel: &Panel) -> (Range<f64>, Range<f64>) {
    let points = || panel.series.iter().flat_map(|s| s.points.iter());
    let finite = |v: f64| v.is_finite() && (panel.x_scale == Scale::Linear || v > 0.0);
    let xs: Vec<f64> = points().map(|p| p.0).filter(|&x| finite(x)).collect();
    let ys: Vec<f64> = points()
        .filter(|p| finite(p.0))
        .map(|p| p.1)
        .filter(|y| y.is_finite())
        .collect();
    let span = |v: &[f64], default: Range<f64>| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && hi.is_finite() {
            if hi > lo {
                lo..hi
            } else {
                let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
                lo - pad..hi + pad
            }
        } else {
            default
        }
    };
    let x = span(
        &xs,
        if panel.x_scale == Scale::Log {
            0.1..10.0
        } else {
            0.0..1.0
        },
    );
    let y = span(&ys, 0.0..1.0);
    let x = match panel.x_scale {
        Scale::Linear => x,
        Scale::Log => x.start / 1.3..x.end * 1.3,
    };
    // Headroom above for the legend.
    let pad = (y.end - y.start) * 0.08;
    (x, y.start - pad..y.end + pad * 3.0)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), ReproduceError> {
    if let Some(map) = &panel.heatmap {
        return draw_heatmap(area, &panel.title, map);
    }
    let (x, y) = panel.ranges.clone().unwrap_or_else(|| data_ranges(panel));
    match panel.x_scale {
        Scale::Linear => draw_on(area, panel, x, y),
        Scale::Log => draw_on(area, panel, x.log_scale(), y),
    }
}

/// Pixels left of the cells for the row labels, and above them for the
/// title and the column labels.
const HEATMAP_MARGIN: (i32, i32) = (84, 64);

fn draw_heatmap<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    map: &Heatmap,
) -> Result<(), ReproduceError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| figure(e);
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let centred = |size: u32| {
        (FONT, size)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Center))
    };
    area.draw(&Text::new(
        fit(title, 15, w as u32),
        (w / 2, 16),
        centred(15),
    ))
    .map_err(err)?;
    let rows = map.values.len().max(1) as i32;
    let columns = map.column_labels.len().max(1) as i32;
    let (left, top) = HEATMAP_MARGIN;
    let cell_w = ((w - left - 12) / columns).max(1);
    let cell_h = ((h - top - 12) / rows).max(1);
    for (c, label) in map.column_labels.iter().enumerate() {
        let x = left + c as i32 * cell_w + cell_w / 2;
        area.draw(&Text::new(label.clone(), (x, top - 14), centred(13)))
            .map_err(err)?;
    }
    for (r, row) in map.values.iter().enumerate() {
        let y0 = top + r as i32 * cell_h;
        if let Some(label) = map.row_labels.get(r) {
            area.draw(&Text::new(
                label.clone(),
                (left - 8, y0 + cell_h / 2),
                (FONT, 13)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Right, VPos::Center)),
            ))
            .map_err(err)?;
        }
        for (c, value) in row.iter().enumerate() {
            let x0 = left + c as i32 * cell_w;
            let share = value.map(|v| (v / map.max.max(1e-9)).clamp(0.0, 1.0));
            let fill = match share {
                // White to matplotlib's dark blue.
                Some(t) => RGBColor(
                    (255.0 - t * (255.0 - 8.0)) as u8,
                    (255.0 - t * (255.0 - 48.0)) as u8,
                    (255.0 - t * (255.0 - 107.0)) as u8,
                ),
                None => RGBColor(200, 200, 200),
            };
            area.draw(&Rectangle::new(
                [(x0, y0), (x0 + cell_w - 2, y0 + cell_h - 2)],
                fill.filled(),
            ))
            .map_err(err)?;
            let text = value.map_or("—".to_string(), |v| format!("{v:.1}"));
            let ink = if share.is_some_and(|t| t > 0.55) {
                WHITE
            } else {
                BLACK
            };
            area.draw(&Text::new(
                text,
                (x0 + cell_w / 2 - 1, y0 + cell_h / 2 - 1),
                (FONT, 14)
                    .into_font()
                    .color(&ink)
                    .pos(Pos::new(HPos::Center, VPos::Center)),
            ))
            .map_err(err)?;
        }
    }
    Ok(())
}

fn draw_on<DB, X>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x: X,
    y: Range<f64>,
) -> Result<(), ReproduceError>
where
    DB: DrawingBackend,
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| figure(e);
    let (w, _) = area.dim_in_pixel();
    let mut chart = ChartBuilder::on(area)
        .caption(fit(&panel.title, 15, w), (FONT, 15).into_font())
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(if panel.y_label.is_empty() { 48 } else { 62 })
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FONT, 12).into_font())
        .axis_desc_style((FONT, 13).into_font())
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_labels(8)
        .y_labels(7)
        .draw()
        .map_err(err)?;
    let mut legend = false;
    for s in &panel.series {
        let color = RGBColor(s.color[0], s.color[1], s.color[2]);
        let drawn = if s.markers {
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 4, color.filled())))
                .map_err(err)?
        } else {
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))
                .map_err(err)?
        };
        if !s.label.is_empty() {
            legend = true;
            drawn.label(s.label.as_str()).legend(move |(lx, ly)| {
                Rectangle::new([(lx, ly - 4), (lx + 16, ly + 4)], color.filled())
            });
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .label_font((FONT, 12).into_font())
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure(scale: Scale) -> Figure {
        Figure::new(
            "a title long enough to need cutting at some point, if the figure were narrow: it is not".to_string(),
            vec![Panel {
                title: "attack success".into(),
                x_label: "ε".into(),
                y_label: "goals".into(),
                x_scale: scale,
                ranges: None,
                series: vec![Series {
                    label: "learned".into(),
                    color: PALETTE[0],
                    points: vec![(0.05, 1.0), (0.5, 3.0), (4.0, 9.0)],
                    markers: false,
                }],
                heatmap: None,
            }],
            1,
        )
    }

    #[test]
    fn draws_a_heatmap_with_its_values_and_a_missing_cell() {
        let figure = Figure::new(
            "transfer",
            vec![Panel {
                title: "point StateUnaware".into(),
                heatmap: Some(Heatmap {
                    row_labels: vec!["s0".into(), "s1".into()],
                    column_labels: vec!["s0".into(), "s1".into(), "finetune".into()],
                    values: vec![
                        vec![Some(8.0), Some(2.5), None],
                        vec![Some(0.0), Some(7.25), Some(1.0)],
                    ],
                    max: 8.0,
                }),
                ..Panel::default()
            }],
            1,
        );
        let svg = figure.to_svg().unwrap();
        for text in ["8.0", "2.5", "7.2", "—", "finetune", "s1"] {
            assert!(svg.contains(text), "{text} missing from the heat map");
        }
        assert_eq!(&figure.to_png().unwrap()[1..4], b"PNG");
    }

    #[test]
    fn draws_png_and_svg_on_both_scales() {
        for scale in [Scale::Linear, Scale::Log] {
            let png = figure(scale).to_png().unwrap();
            assert_eq!(&png[1..4], b"PNG");
            let svg = figure(scale).to_svg().unwrap();
            assert!(svg.contains("<svg") && svg.contains("learned"));
        }
    }

    #[test]
    fn long_titles_are_cut_to_fit_and_empty_panels_still_draw() {
        assert_eq!(fit("short", 18, 640), "short");
        let cut = fit(&"x".repeat(500), 18, 640);
        assert!(cut.ends_with('…') && cut.chars().count() < 80);
        let empty = Figure::new("empty", vec![Panel::default()], 2);
        assert!(empty.to_png().is_ok());
    }
}
