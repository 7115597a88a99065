//! Publication line figures with plotters: one style for every figure (the shipped DejaVu Sans, so
//! a fresh machine lays out text the same; the Okabe–Ito colour-blind-safe palette; axis labels
//! with units), written as SVG and PNG side by side.
//!
//! Sizes: one journal column is 89 mm, two columns 183 mm. The SVG is 1 px = 0.25 mm (356 × 267 px
//! or 732 × 366 px); the PNG is drawn at 3× that (≈ 300 dpi at print size).

use super::ReportError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Okabe & Ito (2008) colour-blind-safe palette (black first, yellow last: least visible on white).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
    RGBColor(240, 228, 66),
];

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTERED: OnceLock<bool> = OnceLock::new();

/// Registers the shipped font as plotters' `sans-serif` (once per process).
pub(crate) fn register_font() -> Result<(), ReportError> {
    let ok = REGISTERED.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if *ok { Ok(()) } else { Err(ReportError::Font) }
}

/// Figure width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Width {
    /// One journal column (89 mm).
    Single,
    /// Two columns (183 mm).
    Double,
}

impl Width {
    /// SVG size in px (1 px = 0.25 mm).
    pub fn svg_px(self) -> (u32, u32) {
        match self {
            Width::Single => (356, 267),
            Width::Double => (732, 366),
        }
    }
}

/// Marker drawn at a series' samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Marker {
    /// Filled circle.
    #[default]
    Circle,
    /// Hollow square, larger than the circles (e.g. the current setting).
    Square,
    /// Filled triangle, larger (e.g. the recommended setting).
    Triangle,
}

/// One line, optionally with a band (e.g. mean ± SD), error bars and markers.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Lower and upper band edges at `x` (same length), drawn as a translucent area.
    pub band: Option<(Vec<f64>, Vec<f64>)>,
    /// Draw points at the samples.
    pub points: bool,
    /// Palette index.
    pub colour: usize,
    /// Dashed line.
    pub dashed: bool,
    /// Half-lengths of vertical error bars at `x` (same length; e.g. one SD), drawn with caps.
    pub error: Option<Vec<f64>>,
    /// Marker of the points.
    pub marker: Marker,
    /// Draw the line through the points (false: markers only; the legend shows the marker).
    pub line: bool,
    /// A reference drawn for comparison (e.g. a published value), not data: a figure whose only
    /// series are references is refused like an empty one.
    pub reference: bool,
}

impl Series {
    pub fn line(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>, colour: usize) -> Self {
        Series {
            label: label.into(),
            x,
            y,
            band: None,
            points: false,
            colour,
            dashed: false,
            error: None,
            marker: Marker::Circle,
            line: true,
            reference: false,
        }
    }

    /// A dashed reference line (not data; see [`Series::reference`]).
    pub fn reference(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>, colour: usize) -> Self {
        Series { dashed: true, reference: true, ..Series::line(label, x, y, colour) }
    }

    /// Whether the series has a point to draw: a finite (x, y) pair (with y > 0 on a log axis).
    pub fn has_data(&self, log_y: bool) -> bool {
        finite_pairs(&self.x, &self.y).iter().any(|(_, y)| !log_y || *y > 0.0)
    }

    /// Markers only, no line.
    pub fn markers(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>, colour: usize, marker: Marker) -> Self {
        Series { points: true, marker, line: false, ..Series::line(label, x, y, colour) }
    }

    /// The y extent of the error bars (y ± e), for the axis range.
    fn error_extent(&self) -> Vec<f64> {
        match &self.error {
            Some(e) => self.y.iter().zip(e).flat_map(|(y, e)| [y - e, y + e]).collect(),
            None => Vec::new(),
        }
    }
}

/// A line figure: title, axis labels (with units), series; optional log y axis.
#[derive(Debug, Clone)]
pub struct LineFigure {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub width: Width,
    pub log_y: bool,
}

/// Finite (x, y) pairs of a series (NaN samples are gaps and are dropped).
fn finite_pairs(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    x.iter().zip(y).filter(|(a, b)| a.is_finite() && b.is_finite()).map(|(a, b)| (*a, *b)).collect()
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && (!log || *v > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return None;
    }
    if log {
        let (l, h) = (lo.log10(), hi.log10());
        let pad = ((h - l) * 0.05).max(0.02);
        return Some((10f64.powf(l - pad), 10f64.powf(h + pad)));
    }
    let pad = if hi > lo { (hi - lo) * 0.05 } else { lo.abs().max(1.0) * 0.05 };
    Some((lo - pad, hi + pad))
}

impl LineFigure {
    /// Removes the series without a point to draw ([`Series::has_data`]) and returns their
    /// labels, for a caller that draws the rest and says what is missing (the report stages do).
    pub fn drop_empty_series(&mut self) -> Vec<String> {
        let log_y = self.log_y;
        let (keep, dropped): (Vec<Series>, Vec<Series>) =
            std::mem::take(&mut self.series).into_iter().partition(|s| s.has_data(log_y));
        self.series = keep;
        dropped.into_iter().map(|s| s.label).collect()
    }

    /// Writes `<stem>.svg` and `<stem>.png` (PNG at 3× the SVG size); returns both paths. Nothing
    /// is written, and the error says why, for a figure that would be blank or lie by omission:
    /// a series without a point to draw ([`ReportError::EmptySeries`]: drop it first with
    /// [`LineFigure::drop_empty_series`] to draw the others), or no data series at all, only
    /// references or none ([`ReportError::NoData`]); or on I/O.
    pub fn write(&self, stem: &Path) -> Result<Vec<PathBuf>, ReportError> {
        self.write_scaled(stem, 3)
    }

    /// [`LineFigure::write`] with the PNG at `png_scale` (≥ 1) times the SVG size.
    pub fn write_scaled(&self, stem: &Path, png_scale: u32) -> Result<Vec<PathBuf>, ReportError> {
        let k = png_scale.max(1);
        if let Some(s) = self.series.iter().find(|s| !s.has_data(self.log_y)) {
            return Err(ReportError::EmptySeries { figure: self.title.clone(), series: s.label.clone() });
        }
        if !self.series.iter().any(|s| !s.reference) {
            return Err(ReportError::NoData(self.title.clone()));
        }
        register_font()?;
        let all_x = self.series.iter().flat_map(|s| s.x.iter().copied());
        let xr = range(all_x, false).ok_or_else(|| ReportError::NoData(self.title.clone()))?;
        let all_y = self.series.iter().flat_map(|s| {
            let b = s.band.iter().flat_map(|(lo, hi)| lo.iter().chain(hi.iter()).copied());
            s.y.iter().copied().chain(b).chain(s.error_extent()).collect::<Vec<_>>()
        });
        let yr = range(all_y, self.log_y).ok_or_else(|| ReportError::NoData(self.title.clone()))?;
        if let Some(d) = stem.parent() {
            std::fs::create_dir_all(d).map_err(|source| ReportError::Io { path: d.to_path_buf(), source })?;
        }
        let svg = stem.with_extension("svg");
        let png = stem.with_extension("png");
        let (w, h) = self.width.svg_px();
        {
            let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
            self.draw(&root, xr, yr, 1.0).map_err(|e| ReportError::draw(&svg, e))?;
            root.present().map_err(|e| ReportError::draw(&svg, e))?;
        }
        {
            let root = BitMapBackend::new(&png, (k * w, k * h)).into_drawing_area();
            self.draw(&root, xr, yr, f64::from(k)).map_err(|e| ReportError::draw(&png, e))?;
            root.present().map_err(|e| ReportError::draw(&png, e))?;
        }
        Ok(vec![svg, png])
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        xr: (f64, f64),
        yr: (f64, f64),
        scale: f64,
    ) -> Result<(), Box<dyn std::error::Error + 'static>>
    where
        DB::ErrorType: 'static,
    {
        let px = |v: f64| (v * scale).round() as u32;
        let font = |size: f64| ("sans-serif", size * scale).into_font();
        root.fill(&WHITE)?;
        let mut builder = ChartBuilder::on(root);
        builder
            .caption(&self.title, font(11.0))
            .margin(px(6.0))
            .x_label_area_size(px(30.0))
            .y_label_area_size(px(44.0));
        let line_w = px(1.2).max(1);
        if self.log_y {
            let mut chart = builder.build_cartesian_2d(xr.0..xr.1, (yr.0..yr.1).log_scale())?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .label_style(font(8.0))
                .axis_desc_style(font(9.0))
                .light_line_style(WHITE)
                .draw()?;
            for s in &self.series {
                let c = PALETTE[s.colour % PALETTE.len()];
                let pts = finite_pairs(&s.x, &s.y);
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(line_w)))?
                    .label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2)));
                if s.points {
                    chart.draw_series(pts.iter().map(|p| Circle::new(*p, px(2.0), c.filled())))?;
                }
            }
            chart.configure_series_labels().label_font(font(8.0)).border_style(BLACK).background_style(WHITE).draw()?;
            return Ok(());
        }
        let mut chart = builder.build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(font(8.0))
            .axis_desc_style(font(9.0))
            .light_line_style(WHITE)
            .draw()?;
        for s in &self.series {
            let c = PALETTE[s.colour % PALETTE.len()];
            if let Some((lo, hi)) = &s.band {
                let upper = finite_pairs(&s.x, hi);
                let mut lower = finite_pairs(&s.x, lo);
                lower.reverse();
                let poly: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
                if poly.len() >= 3 {
                    chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.2).filled())))?;
                }
            }
            let pts = finite_pairs(&s.x, &s.y);
            let style = c.stroke_width(line_w);
            if let Some(e) = &s.error {
                // Vertical bars with caps of 1.5 % of the x range each side.
                let cap = (xr.1 - xr.0) * 0.015;
                let bars: Vec<Vec<(f64, f64)>> =
                    s.x.iter()
                        .zip(&s.y)
                        .zip(e)
                        .filter(|((x, y), e)| x.is_finite() && y.is_finite() && e.is_finite())
                        .flat_map(|((x, y), e)| {
                            let (lo, hi) = (y - e, y + e);
                            [
                                vec![(*x, lo), (*x, hi)],
                                vec![(x - cap, lo), (x + cap, lo)],
                                vec![(x - cap, hi), (x + cap, hi)],
                            ]
                        })
                        .collect();
                chart.draw_series(bars.into_iter().map(|b| PathElement::new(b, c.stroke_width(px(1.0).max(1)))))?;
            }
            let series = if !s.line {
                let r = px(4.0) as i32;
                let sw = px(1.5).max(1);
                // One arm per marker: each shape is its own element type (data points and legend).
                macro_rules! markers {
                    ($shape:expr) => {{
                        let anno = chart.draw_series(pts.iter().map(|p| EmptyElement::at(*p) + $shape))?;
                        if !s.label.is_empty() {
                            anno.label(s.label.clone()).legend(move |(x, y)| EmptyElement::at((x + 7, y)) + $shape);
                        }
                    }};
                }
                match s.marker {
                    Marker::Circle => markers!(Circle::new((0, 0), r / 2 + 1, c.filled())),
                    Marker::Square => markers!(Rectangle::new([(-r, -r), (r, r)], c.stroke_width(sw))),
                    Marker::Triangle => markers!(TriangleMarker::new((0, 0), r + 1, c.filled())),
                }
                continue;
            } else if s.dashed {
                // Dashes: every other segment of ~2 % of the x range.
                let seg = (xr.1 - xr.0) * 0.02;
                let mut parts: Vec<Vec<(f64, f64)>> = Vec::new();
                let mut cur: Vec<(f64, f64)> = Vec::new();
                for p in &pts {
                    let on = (((p.0 - xr.0) / seg).floor() as i64) % 2 == 0;
                    if on {
                        cur.push(*p);
                    } else if !cur.is_empty() {
                        parts.push(std::mem::take(&mut cur));
                    }
                }
                if !cur.is_empty() {
                    parts.push(cur);
                }
                chart.draw_series(parts.into_iter().map(|p| PathElement::new(p, style)))?
            } else {
                chart.draw_series(LineSeries::new(pts.clone(), style))?
            };
            // An unlabelled series (a second reference line) has no legend entry.
            if !s.label.is_empty() {
                series
                    .label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2)));
            }
            if s.points {
                chart.draw_series(pts.iter().map(|p| Circle::new(*p, px(2.0), c.filled())))?;
            }
        }
        chart.configure_series_labels().label_font(font(8.0)).border_style(BLACK).background_style(WHITE).draw()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A figure with a band, a dashed line, points and a log axis writes a well-formed SVG holding
    /// its title, axis labels and one path per line, and a PNG of 3× the SVG size.
    #[test]
    fn figures_are_valid_svg_and_png_with_their_labels() {
        let dir = std::env::temp_dir().join(format!("propel-plot-{}", std::process::id()));
        let x: Vec<f64> = (0..=100).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| (v / 100.0 * std::f64::consts::TAU).sin()).collect();
        let mut s = Series::line("mean", x.clone(), y.clone(), 1);
        s.band = Some((y.iter().map(|v| v - 0.2).collect(), y.iter().map(|v| v + 0.2).collect()));
        let mut d = Series::line("simulated", x.clone(), y.iter().map(|v| 0.5 * v).collect(), 2);
        d.dashed = true;
        let f = LineFigure {
            title: "Lever angle".into(),
            x_label: "cycle (%)".into(),
            y_label: "angle (°)".into(),
            series: vec![s, d],
            width: Width::Single,
            log_y: false,
        };
        let out = f.write(&dir.join("lever")).unwrap();
        let svg = std::fs::read_to_string(&out[0]).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{}", &svg[..80]);
        for t in ["Lever angle", "cycle (%)", "angle (°)", "mean", "simulated"] {
            assert!(svg.contains(t), "SVG lacks {t}");
        }
        let png = std::fs::read(&out[1]).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let w = u32::from_be_bytes([png[16], png[17], png[18], png[19]]);
        let h = u32::from_be_bytes([png[20], png[21], png[22], png[23]]);
        assert_eq!((w, h), (3 * 356, 3 * 267));
        let g = LineFigure {
            title: "Convergence".into(),
            x_label: "evaluations".into(),
            y_label: "I (J/m)".into(),
            series: vec![Series {
                points: true,
                ..Series::line("GA", x.clone(), x.iter().map(|v| 1000.0 / (1.0 + v)).collect(), 1)
            }],
            width: Width::Double,
            log_y: true,
        };
        assert!(g.write(&dir.join("conv")).is_ok());
        let empty = LineFigure { series: vec![Series::line("none", vec![f64::NAN], vec![1.0], 0)], ..g };
        assert!(empty.write(&dir.join("empty")).unwrap_err().to_string().contains("no finite data"));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A series without a finite point is refused with [`ReportError::EmptySeries`] naming it
    /// (a legend entry over nothing), and nothing is written; [`LineFigure::drop_empty_series`]
    /// takes it out and names it, and the rest draws. A figure of reference lines only, or
    /// without series, is [`ReportError::NoData`]; on a log axis a series of values ≤ 0 is empty.
    #[test]
    fn empty_series_are_refused_not_drawn_blank() {
        let dir = std::env::temp_dir().join(format!("propel-plot-empty-{}", std::process::id()));
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        let data = Series::line("data", x.clone(), x.iter().map(|v| v * v).collect(), 1);
        let gaps = Series::line("gaps", x.clone(), vec![f64::NAN; 10], 2);
        let paper = Series::reference("paper", vec![0.0, 9.0], vec![40.0; 2], 0);
        let mut f = LineFigure {
            title: "S01: test".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![data.clone(), gaps, paper.clone()],
            width: Width::Single,
            log_y: false,
        };
        let e = f.write(&dir.join("mixed")).unwrap_err();
        assert!(
            matches!(&e, ReportError::EmptySeries { figure, series } if figure == "S01: test" && series == "gaps"),
            "{e:?}"
        );
        assert!(!dir.join("mixed.svg").exists() && !dir.join("mixed.png").exists());
        // No point in x either: the same.
        let no_x = LineFigure {
            series: vec![data.clone(), Series::line("no x", vec![f64::NAN; 3], vec![1.0; 3], 3)],
            ..f.clone()
        };
        assert!(
            matches!(no_x.write(&dir.join("no_x")), Err(ReportError::EmptySeries { series, .. }) if series == "no x")
        );
        assert_eq!(f.drop_empty_series(), vec!["gaps".to_string()]);
        assert_eq!(f.series.len(), 2);
        assert!(f.write(&dir.join("mixed")).is_ok());
        // References only: nothing measured or simulated to show.
        let refs = LineFigure { series: vec![paper], ..f.clone() };
        assert!(matches!(refs.write(&dir.join("refs")), Err(ReportError::NoData(t)) if t == "S01: test"));
        let none = LineFigure { series: vec![], ..f.clone() };
        assert!(matches!(none.write(&dir.join("none")), Err(ReportError::NoData(_))));
        // A log axis cannot show y ≤ 0.
        let log =
            LineFigure { series: vec![data, Series::line("zero", x.clone(), vec![0.0; 10], 2)], log_y: true, ..f };
        assert!(
            matches!(log.write(&dir.join("log")), Err(ReportError::EmptySeries { series, .. }) if series == "zero")
        );
        assert!(!dir.join("refs.svg").exists() && !dir.join("log.svg").exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
