//! Publication "range" figures: categories as rows on the y axis, values on the x axis, one thick
//! bar per interval (e.g. a measured range of a quantity per subject or condition) with optional
//! SD whiskers at either end, point values as dots with error bars, and dashed vertical reference
//! lines (e.g. a published value). Same style as [`super::plot`]: the shipped DejaVu Sans, the
//! Okabe–Ito palette, SVG at the [`Width`]'s px size (1 px = 0.25 mm) and PNG at `png_scale`× it.
//!
//! Layout: in each row, the k-th of the n series with a mark there sits at the row's centre +
//! (k − (n − 1)/2) · 0.8/n rows (down the page), so the series of one category sit side by side
//! and a row with one series is centred. The SVG height is the Width's height, or
//! `60 + legend + 14 · rows · max(1, ⌈n/2⌉)` px when that is taller (each series keeps ≥ 5.6 px),
//! where `legend = 10 · entries + 10` px is a band above the first row that holds the legend, so
//! the legend never covers a bar. Category names longer than 45 % of the width are shortened
//! with "…".

use super::ReportError;
use super::plot::{PALETTE, Width};
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One horizontal interval on a category row: drawn as a thick bar from `lo` to `hi`, with optional
/// whiskers (error bars) at each end: `lo_err` extends lo ± lo_err, `hi_err` hi ± hi_err (SD).
/// A point value (lo == hi) is drawn as a filled circle with the whiskers as an error bar.
/// Values are in the unit of the figure's x axis; `category` indexes [`RangeFigure::categories`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub category: usize,
    pub lo: f64,
    pub hi: f64,
    pub lo_err: f64,
    pub hi_err: f64,
}

/// One legend entry's intervals, same colour; NaN fields are skipped (a NaN err = no whisker).
/// An interval with only one finite end is drawn as a point there; `colour` is a [`PALETTE`] index.
#[derive(Debug, Clone)]
pub struct RangeSeries {
    pub label: String,
    pub colour: usize,
    pub intervals: Vec<Interval>,
}

/// A vertical reference line across all rows (e.g. the paper's 0.9 s), dashed, labelled in the legend.
#[derive(Debug, Clone)]
pub struct Reference {
    pub label: String,
    pub value: f64,
    pub colour: usize,
}

/// Categories on the y axis (top to bottom in the given order, names as tick labels), values on x.
#[derive(Debug, Clone)]
pub struct RangeFigure {
    pub title: String,
    pub x_label: String,
    pub categories: Vec<String>,
    pub series: Vec<RangeSeries>,
    pub references: Vec<Reference>,
    pub width: Width,
    /// PNG pixel multiple of the SVG size (>= 1; 3 gives ~300 dpi at print size).
    pub png_scale: u32,
}

/// SVG px outside the rows: margins, caption and x axis labels.
const OVERHEAD_PX: u32 = 60;
/// Minimum SVG px per category row for up to two series (more series: one more row height per two).
const ROW_PX: u32 = 14;
/// Largest PNG side in px (bounds the bitmap allocation for absurd category counts).
const MAX_PNG_PX: u32 = 32_768;

/// The y axis: continuous rows (so series can sit between them) whose only ticks are the rows'
/// centres 0..n, labelled by the chart's formatter.
struct Rows {
    inner: RangedCoordf64,
    n: usize,
}

impl Ranged for Rows {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() { Vec::new() } else { (0..self.n).map(|i| i as f64).collect() }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// How an interval is drawn: a bar (lo < hi) or a point, with the whiskers' centres and half-widths.
struct Mark {
    y: f64,
    lo: f64,
    hi: f64,
    whiskers: Vec<(f64, f64)>,
}

fn finite_err(e: f64) -> Option<f64> {
    (e.is_finite() && e != 0.0).then_some(e.abs())
}

/// The drawable form of an interval, or None when it has no finite end.
fn mark(iv: &Interval, y: f64) -> Option<Mark> {
    let (lo, hi) = match (iv.lo.is_finite(), iv.hi.is_finite()) {
        (true, true) => (iv.lo.min(iv.hi), iv.lo.max(iv.hi)),
        (true, false) => (iv.lo, iv.lo),
        (false, true) => (iv.hi, iv.hi),
        (false, false) => return None,
    };
    let mut whiskers = Vec::new();
    if iv.lo.is_finite()
        && let Some(e) = finite_err(iv.lo_err)
    {
        whiskers.push((iv.lo, e));
    }
    if iv.hi.is_finite()
        && let Some(e) = finite_err(iv.hi_err)
    {
        // A point with equal errors has one error bar, not two on top of each other.
        if !whiskers.contains(&(iv.hi, e)) {
            whiskers.push((iv.hi, e));
        }
    }
    Some(Mark { y, lo, hi, whiskers })
}

impl RangeFigure {
    fn rows(&self) -> usize {
        self.categories.len()
    }

    /// y of category `cat`'s centre: the first category is at the top.
    fn row_y(&self, cat: usize) -> f64 {
        (self.rows() - 1 - cat) as f64
    }

    /// Vertical offset (rows, up positive) of series k in category `cat`, among the series that
    /// have a mark there (a row with one series is centred): the first series is uppermost.
    fn series_offset(&self, cat: usize, k: usize) -> f64 {
        let present: Vec<usize> = (0..self.series.len())
            .filter(|&j| {
                self.series[j].intervals.iter().any(|iv| iv.category == cat && (iv.lo.is_finite() || iv.hi.is_finite()))
            })
            .collect();
        let n = present.len().max(1) as f64;
        let pos = present.iter().position(|&j| j == k).unwrap_or(0) as f64;
        -(pos - (n - 1.0) / 2.0) * 0.8 / n
    }

    /// The marks of series k that fall on an existing category.
    fn marks(&self, k: usize) -> Vec<Mark> {
        let Some(s) = self.series.get(k) else { return Vec::new() };
        s.intervals
            .iter()
            .filter(|iv| iv.category < self.rows())
            .filter_map(|iv| mark(iv, self.row_y(iv.category) + self.series_offset(iv.category, k)))
            .collect()
    }

    fn legend_entries(&self) -> usize {
        let drawn = (0..self.series.len()).filter(|&k| !self.marks(k).is_empty()).count();
        drawn + self.references.iter().filter(|r| r.value.is_finite()).count()
    }

    /// Height of the legend band above the first row, in SVG px (0 without a legend).
    fn legend_px(&self) -> u32 {
        match u32::try_from(self.legend_entries()) {
            Ok(0) => 0,
            Ok(n) => n.saturating_mul(10).saturating_add(10),
            Err(_) => u32::MAX,
        }
    }

    /// SVG size in px: the Width's, taller when the rows need it (see the module docs).
    fn svg_size(&self) -> (u32, u32) {
        let (w, h0) = self.width.svg_px();
        let per_row = ROW_PX.saturating_mul(u32::try_from(self.series.len().div_ceil(2).max(1)).unwrap_or(u32::MAX));
        let rows = u32::try_from(self.rows()).unwrap_or(u32::MAX);
        let h = OVERHEAD_PX.saturating_add(self.legend_px()).saturating_add(rows.saturating_mul(per_row));
        (w, h.max(h0))
    }

    /// x range: every finite bar end, whisker end and reference value, padded 5 %.
    fn x_range(&self) -> Option<(f64, f64)> {
        let mut vals = Vec::new();
        for k in 0..self.series.len() {
            for m in self.marks(k) {
                vals.push(m.lo);
                vals.push(m.hi);
                for (c, e) in m.whiskers {
                    vals.push(c - e);
                    vals.push(c + e);
                }
            }
        }
        if vals.is_empty() {
            return None;
        }
        vals.extend(self.references.iter().map(|r| r.value));
        let (lo, hi) = vals
            .into_iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if !lo.is_finite() || !hi.is_finite() {
            return None;
        }
        let pad = if hi > lo { (hi - lo) * 0.05 } else { lo.abs().max(1.0) * 0.05 };
        let (a, b) = (lo - pad, hi + pad);
        (a.is_finite() && b.is_finite()).then_some((a, b))
    }

    /// Removes the series without a mark to draw (no interval with a finite end on an existing
    /// category) and returns their labels, for a caller that draws the rest and says what is
    /// missing (the report stages do).
    pub fn drop_empty_series(&mut self) -> Vec<String> {
        let empty: Vec<bool> = (0..self.series.len()).map(|k| self.marks(k).is_empty()).collect();
        let mut dropped = Vec::new();
        let mut k = 0;
        self.series.retain(|s| {
            let keep = !empty[k];
            k += 1;
            if !keep {
                dropped.push(s.label.clone());
            }
            keep
        });
        dropped
    }

    /// Writes `<stem>.svg` and `<stem>.png`, returns both paths. Nothing is written, and the
    /// error says why, when categories is empty, when a series has no mark to draw
    /// ([`ReportError::EmptySeries`]: drop it first with [`RangeFigure::drop_empty_series`] to
    /// draw the others), when no interval has a finite value, or on I/O errors (message names
    /// the file).
    pub fn write(&self, stem: &Path) -> Result<Vec<PathBuf>, ReportError> {
        if self.categories.is_empty() {
            return Err(ReportError::NoCategories(self.title.clone()));
        }
        if let Some(k) = (0..self.series.len()).find(|&k| self.marks(k).is_empty()) {
            return Err(ReportError::EmptySeries { figure: self.title.clone(), series: self.series[k].label.clone() });
        }
        super::plot::register_font()?;
        let xr = self.x_range().ok_or_else(|| ReportError::NoData(self.title.clone()))?;
        let scale = self.png_scale.max(1);
        let (w, h) = self.svg_size();
        let (pw, ph) = match (w.checked_mul(scale), h.checked_mul(scale)) {
            (Some(a), Some(b)) if a <= MAX_PNG_PX && b <= MAX_PNG_PX => (a, b),
            _ => {
                return Err(ReportError::TooLarge { title: self.title.clone(), w, h, scale, max: MAX_PNG_PX });
            }
        };
        if let Some(d) = stem.parent() {
            std::fs::create_dir_all(d).map_err(|source| ReportError::Io { path: d.to_path_buf(), source })?;
        }
        let svg = stem.with_extension("svg");
        let png = stem.with_extension("png");
        {
            let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
            self.draw(&root, xr, 1.0).map_err(|e| ReportError::draw(&svg, e))?;
            root.present().map_err(|e| ReportError::draw(&svg, e))?;
        }
        {
            let root = BitMapBackend::new(&png, (pw, ph)).into_drawing_area();
            self.draw(&root, xr, f64::from(scale)).map_err(|e| ReportError::draw(&png, e))?;
            root.present().map_err(|e| ReportError::draw(&png, e))?;
        }
        Ok(vec![svg, png])
    }

    /// Tick labels: category names, shortened with "…" to fit `max_px` SVG px at font 8.
    fn tick_names(&self, max_px: f64) -> Vec<String> {
        let font = ("sans-serif", 8.0).into_font();
        let width = |s: &str| font.box_size(s).map(|(w, _)| f64::from(w)).unwrap_or(5.5 * s.chars().count() as f64);
        self.categories
            .iter()
            .map(|name| {
                if width(name) <= max_px {
                    return name.clone();
                }
                // Binary search for the longest prefix that fits with the ellipsis.
                let chars: Vec<char> = name.chars().collect();
                let cut = |n: usize| -> String { chars.iter().take(n).chain(std::iter::once(&'…')).collect() };
                let (mut fits, mut too_long) = (0, chars.len());
                while too_long - fits > 1 {
                    let mid = fits + (too_long - fits) / 2;
                    if width(&cut(mid)) <= max_px { fits = mid } else { too_long = mid }
                }
                cut(fits)
            })
            .collect()
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        xr: (f64, f64),
        scale: f64,
    ) -> Result<(), Box<dyn std::error::Error + 'static>>
    where
        DB::ErrorType: 'static,
    {
        let px = |v: f64| (v * scale).round() as u32;
        let font = |size: f64| ("sans-serif", size * scale).into_font();
        root.fill(&WHITE)?;
        let (svg_w, _) = self.width.svg_px();
        // y label area: the longest (shortened) name plus tick and gap, at most 45 % of the width.
        let cap = 0.45 * f64::from(svg_w);
        let names = self.tick_names(cap - 12.0);
        let label_font = ("sans-serif", 8.0).into_font();
        let longest =
            names.iter().filter_map(|n| label_font.box_size(n).ok()).map(|(w, _)| f64::from(w)).fold(0.0, f64::max);
        let y_area = (longest + 12.0).clamp(20.0, cap);

        let area = root.margin(px(6.0), px(6.0), px(6.0), px(10.0));
        let area = area.titled(&self.title, font(11.0))?;
        let x_area = px(30.0);
        let plot_h = f64::from(area.dim_in_pixel().1.saturating_sub(x_area + px(4.0)).max(1));
        // The legend band, in rows: band / (rows + band) of the plot height is legend_px × scale.
        let rows = self.rows() as f64;
        let band_px = f64::from(self.legend_px()) * scale;
        let band = if band_px > 0.0 && band_px < 0.8 * plot_h { band_px * rows / (plot_h - band_px) } else { 0.0 };
        let yr = (-0.5, rows - 0.5 + band);
        let row_px = plot_h / (rows + band);

        let mut chart = ChartBuilder::on(&area)
            .margin_top(px(4.0))
            .x_label_area_size(x_area)
            .y_label_area_size(px(y_area))
            .build_cartesian_2d(xr.0..xr.1, Rows { inner: (yr.0..yr.1).into(), n: self.rows() })?;
        let n = self.rows();
        let fmt = |v: &f64| {
            let i = v.round();
            if (v - i).abs() > 1e-6 || i < 0.0 {
                return String::new();
            }
            let i = i as usize;
            if i >= n { String::new() } else { names.get(n - 1 - i).cloned().unwrap_or_default() }
        };
        chart
            .configure_mesh()
            .disable_y_mesh()
            .x_desc(&self.x_label)
            .y_label_formatter(&fmt)
            .label_style(font(8.0))
            .axis_desc_style(font(9.0))
            .light_line_style(WHITE)
            .draw()?;

        // Bars: ~4 px, but at most 70 % of one series' slot so neighbours never touch.
        let slot_px = row_px * 0.8 / self.series.len().max(1) as f64;
        let bar_w = (4.0 * scale).min(0.7 * slot_px).max(1.0).round() as u32;
        let thin = px(1.0).max(1);
        let cap_half = (3.0 * scale).min(0.45 * slot_px).max(1.0).round() as i32;
        let dot_r = (2.5 * scale).min(0.45 * slot_px).max(1.0).round() as u32;

        let refs: Vec<&Reference> = self.references.iter().filter(|r| r.value.is_finite()).collect();
        for r in &refs {
            let c = PALETTE[r.colour % PALETTE.len()];
            chart.draw_series(DashedLineSeries::new(
                vec![(r.value, -0.5), (r.value, rows - 0.5)],
                px(4.0),
                px(3.0),
                c.stroke_width(thin),
            ))?;
        }

        let legend_len = px(14.0) as i32;
        for (k, s) in self.series.iter().enumerate() {
            let marks = self.marks(k);
            if marks.is_empty() {
                continue;
            }
            let c = PALETTE[s.colour % PALETTE.len()];
            let thin_style = c.stroke_width(thin);
            for m in &marks {
                for &(centre, e) in &m.whiskers {
                    let (a, b) = ((centre - e, m.y), (centre + e, m.y));
                    chart.draw_series(std::iter::once(PathElement::new(vec![a, b], thin_style)))?;
                    chart.draw_series([a, b].into_iter().map(|p| {
                        EmptyElement::at(p) + PathElement::new(vec![(0, -cap_half), (0, cap_half)], thin_style)
                    }))?;
                }
                if m.hi > m.lo {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(m.lo, m.y), (m.hi, m.y)],
                        c.stroke_width(bar_w),
                    )))?;
                } else {
                    chart.draw_series(std::iter::once(Circle::new((m.lo, m.y), dot_r, c.filled())))?;
                }
            }
            let anno = chart.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?.label(s.label.clone());
            if marks.iter().any(|m| m.hi > m.lo) {
                anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + legend_len, y)], c.stroke_width(bar_w)));
            } else {
                let half = legend_len / 2;
                anno.legend(move |(x, y)| {
                    EmptyElement::at((x + half, y))
                        + PathElement::new(vec![(-half + 2, 0), (half - 2, 0)], c.stroke_width(thin))
                        + Circle::new((0, 0), dot_r, c.filled())
                });
            }
        }
        for r in &refs {
            let c = PALETTE[r.colour % PALETTE.len()];
            let (dash, gap) = (px(4.0) as i32, px(3.0) as i32);
            chart.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?.label(r.label.clone()).legend(
                move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (dash, 0)], c.stroke_width(thin))
                        + PathElement::new(vec![(dash + gap, 0), (2 * dash + gap, 0)], c.stroke_width(thin))
                },
            );
        }
        if self.legend_entries() > 0 {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .margin(px(4.0))
                .legend_area_size(px(18.0))
                .label_font(font(8.0))
                .border_style(BLACK)
                .background_style(WHITE)
                .draw()?;
        }
        Ok(())
    }
}

/// The paper's Table 1 rows `paper` as a range series in black, category i = `paper[i]`: mean
/// minimum to mean maximum torque with the SDs as whiskers (N·m).
pub fn paper_table1_series(paper: &[crate::paper::Table1Row], label: &str) -> RangeSeries {
    RangeSeries {
        label: label.into(),
        colour: 0,
        intervals: paper
            .iter()
            .enumerate()
            .map(|(c, pr)| Interval {
                category: c,
                lo: pr.min_mean_nm,
                hi: pr.max_mean_nm,
                lo_err: pr.min_sd_nm,
                hi_err: pr.max_sd_nm,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_size(png: &[u8]) -> (u32, u32) {
        let w = u32::from_be_bytes([png[16], png[17], png[18], png[19]]);
        let h = u32::from_be_bytes([png[20], png[21], png[22], png[23]]);
        (w, h)
    }

    fn iv(category: usize, lo: f64, hi: f64, lo_err: f64, hi_err: f64) -> Interval {
        Interval { category, lo, hi, lo_err, hi_err }
    }

    fn sample() -> RangeFigure {
        let categories: Vec<String> =
            ["Subject A", "Subject B", "Subject C", "Wheelchair tennis", "Basketball", "Rugby", "Daily use"]
                .iter()
                .map(|s| s.to_string())
                .collect();
        let push_time = RangeSeries {
            label: "push time".into(),
            colour: 1,
            intervals: (0..7).map(|c| iv(c, 0.8 + 0.05 * c as f64, 0.8 + 0.05 * c as f64, 0.1, 0.1)).collect(),
        };
        let measured = RangeSeries {
            label: "measured range".into(),
            colour: 2,
            intervals: (0..7).map(|c| iv(c, 0.5 + 0.02 * c as f64, 1.2 + 0.03 * c as f64, 0.05, 0.08)).collect(),
        };
        let simulated = RangeSeries {
            label: "simulated range".into(),
            colour: 3,
            // Category 2 has no data; category 4 has no whiskers (NaN err).
            intervals: [0usize, 1, 3, 4, 5, 6]
                .iter()
                .map(|&c| iv(c, 0.6, 1.0 + 0.04 * c as f64, if c == 4 { f64::NAN } else { 0.04 }, f64::NAN))
                .collect(),
        };
        RangeFigure {
            title: "Push time per subject".into(),
            x_label: "time (s)".into(),
            categories,
            series: vec![push_time, measured, simulated],
            references: vec![Reference { label: "paper 0.9 s".into(), value: 0.9, colour: 0 }],
            width: Width::Single,
            png_scale: 3,
        }
    }

    /// 7 categories, a point series and two interval series and a reference: the SVG holds every
    /// name and label; the PNG is 3× the SVG. Height by the documented rule: 3 series → ⌈3/2⌉ = 2
    /// row heights of 14 px per category; legend of 4 entries = 10·4 + 10 = 50 px; 60 + 50 + 7·28 =
    /// 306 px, taller than the single-column 267 px.
    #[test]
    fn range_figure_is_valid_svg_and_png_with_its_labels() {
        let dir = std::env::temp_dir().join(format!("propel-range-{}", std::process::id()));
        let f = sample();
        let out = f.write(&dir.join("push_time")).unwrap();
        assert_eq!(out, vec![dir.join("push_time.svg"), dir.join("push_time.png")]);
        let svg = std::fs::read_to_string(&out[0]).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{}", &svg[..80]);
        assert!(svg.contains(r#"width="356""#) && svg.contains(r#"height="306""#), "{}", &svg[..200]);
        for t in f.categories.iter().map(String::as_str).chain([
            "Push time per subject",
            "time (s)",
            "push time",
            "measured range",
            "simulated range",
            "paper 0.9 s",
        ]) {
            assert!(svg.contains(t), "SVG lacks {t}");
        }
        let png = std::fs::read(&out[1]).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(png_size(&png), (3 * 356, 3 * 306));

        // Few categories, two series, scale 1: the Width's own size (60 + 30 + 2·14 < 366).
        let g = RangeFigure {
            categories: vec!["left".into(), "right".into()],
            series: vec![
                RangeSeries { label: "a".into(), colour: 1, intervals: vec![iv(0, 1.0, 2.0, 0.1, 0.1)] },
                RangeSeries { label: "b".into(), colour: 2, intervals: vec![iv(1, 1.5, 1.5, 0.2, 0.2)] },
            ],
            references: vec![],
            width: Width::Double,
            png_scale: 1,
            ..sample()
        };
        let out = g.write(&dir.join("two")).unwrap();
        assert_eq!(png_size(&std::fs::read(&out[1]).unwrap()), (732, 366));

        // A name far wider than 45 % of the column is shortened with an ellipsis, not drawn whole.
        let long = "very long category name ".repeat(20);
        let l = RangeFigure { categories: vec![long.clone(), "short".into()], ..g };
        let out = l.write(&dir.join("long")).unwrap();
        let svg = std::fs::read_to_string(&out[0]).unwrap();
        assert!(!svg.contains(long.trim_end()) && svg.contains("very long category") && svg.contains('…'));
        assert!(svg.contains("short"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn empty_figures_are_errors() {
        let dir = std::env::temp_dir().join(format!("propel-range-empty-{}", std::process::id()));
        let nan = RangeFigure {
            series: vec![RangeSeries {
                label: "none".into(),
                colour: 1,
                intervals: vec![iv(0, f64::NAN, f64::NAN, 0.1, 0.1)],
            }],
            ..sample()
        };
        assert!(nan.write(&dir.join("nan")).unwrap_err().to_string().contains("no finite data"));
        // An interval on a category that does not exist is not data either.
        let off = RangeFigure {
            series: vec![RangeSeries { label: "off".into(), colour: 1, intervals: vec![iv(7, 1.0, 2.0, 0.0, 0.0)] }],
            ..sample()
        };
        assert!(off.write(&dir.join("off")).unwrap_err().to_string().contains("no finite data"));
        let none = RangeFigure { categories: vec![], ..sample() };
        assert!(none.write(&dir.join("none")).is_err());
        assert!(!dir.join("nan.svg").exists());
        // One empty series beside drawn ones: refused by name, not drawn as a legend entry over
        // nothing; dropped (and named) it leaves a figure that draws.
        let mut mixed = sample();
        mixed.series.push(RangeSeries {
            label: "left arm".into(),
            colour: 4,
            intervals: vec![iv(0, f64::NAN, f64::NAN, 1.0, 1.0), iv(9, 1.0, 2.0, 0.0, 0.0)],
        });
        let e = mixed.write(&dir.join("mixed")).unwrap_err();
        assert!(matches!(&e, ReportError::EmptySeries { series, .. } if series == "left arm"), "{e:?}");
        assert!(!dir.join("mixed.svg").exists());
        assert_eq!(mixed.drop_empty_series(), vec!["left arm".to_string()]);
        assert_eq!(mixed.series.len(), 3);
        assert!(mixed.write(&dir.join("mixed")).is_ok());
        // Only a reference line: no data.
        let refs = RangeFigure { series: vec![], ..sample() };
        assert!(matches!(refs.write(&dir.join("refs")), Err(ReportError::NoData(_))));
        std::fs::remove_dir_all(&dir).ok();
    }
}
