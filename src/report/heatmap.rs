//! Heat maps of a value over a two-dimensional grid (e.g. the tuning objective over lever length ×
//! gear ratio), in the report's one style: cells coloured by the perceptually uniform viridis map
//! (Smith & van der Walt, matplotlib), each cell annotated (e.g. "mean ± SD"), cells without a
//! value grey, chosen cells outlined (the current chair, the recommendation), a colour bar with the
//! value's unit; SVG + PNG like [`super::plot`].

use super::ReportError;
use super::plot::{PALETTE, Width, register_font};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Viridis at 0, 1/8, ..., 1 (matplotlib 3.11 `colormaps['viridis']`, rounded to 8 bits),
/// interpolated linearly between.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 45, 123),
    (59, 82, 139),
    (44, 114, 142),
    (33, 145, 140),
    (40, 174, 128),
    (94, 201, 98),
    (173, 220, 48),
    (253, 231, 37),
];

/// The viridis colour of `t` in 0..1 (clamped).
pub fn viridis(t: f64) -> RGBColor {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |p: u8, q: u8| (f64::from(p) + f * (f64::from(q) - f64::from(p))).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// How a cell is outlined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outline {
    /// Black, thick (e.g. the current chair).
    Current,
    /// Vermilion, inset (e.g. the recommended setting).
    Recommended,
}

/// A heat map: `z[row][col]` over columns `x` and rows `y` (NaN = no value: grey), one text per
/// cell, outlined cells `(col, row, outline)`.
#[derive(Debug, Clone)]
pub struct HeatMap {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// The value's name and unit (the colour bar's label).
    pub z_label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<Vec<f64>>,
    pub text: Vec<Vec<String>>,
    pub outlines: Vec<(usize, usize, Outline)>,
    pub width: Width,
}

/// Tick text of a grid value: the fewest decimals (up to 4) that give it exactly.
fn tick(v: f64) -> String {
    for d in 0..=4 {
        let s = format!("{v:.d$}");
        if (s.parse::<f64>().unwrap_or(f64::NAN) - v).abs() < 1e-9 {
            return s;
        }
    }
    format!("{v:.4}")
}

impl HeatMap {
    /// Writes `<stem>.svg` and `<stem>.png` (PNG at `png_scale` times the SVG size); errors when
    /// the grid is empty, the rows or texts do not match the axes, or no cell has a value.
    pub fn write_scaled(&self, stem: &Path, png_scale: u32) -> Result<Vec<PathBuf>, ReportError> {
        let k = png_scale.max(1);
        register_font()?;
        let shape_ok = !self.x.is_empty()
            && self.z.len() == self.y.len()
            && self.text.len() == self.y.len()
            && self.z.iter().chain(self.text.iter().map(|_| &self.x)).all(|r| r.len() == self.x.len())
            && self.text.iter().all(|r| r.len() == self.x.len());
        let (lo, hi) = self
            .z
            .iter()
            .flatten()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        if !shape_ok || !lo.is_finite() {
            return Err(ReportError::NoData(self.title.clone()));
        }
        if let Some(d) = stem.parent() {
            std::fs::create_dir_all(d).map_err(|source| ReportError::Io { path: d.to_path_buf(), source })?;
        }
        let (svg, png) = (stem.with_extension("svg"), stem.with_extension("png"));
        let (w, h) = self.width.svg_px();
        {
            let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
            self.draw(&root, (lo, hi), 1.0).map_err(|e| ReportError::draw(&svg, e))?;
            root.present().map_err(|e| ReportError::draw(&svg, e))?;
        }
        {
            let root = BitMapBackend::new(&png, (k * w, k * h)).into_drawing_area();
            self.draw(&root, (lo, hi), f64::from(k)).map_err(|e| ReportError::draw(&png, e))?;
            root.present().map_err(|e| ReportError::draw(&png, e))?;
        }
        Ok(vec![svg, png])
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        (lo, hi): (f64, f64),
        scale: f64,
    ) -> Result<(), Box<dyn std::error::Error + 'static>>
    where
        DB::ErrorType: 'static,
    {
        let px = |v: f64| (v * scale).round() as u32;
        let font = |size: f64| ("sans-serif", size * scale).into_font();
        root.fill(&WHITE)?;
        let (w, _) = root.dim_in_pixel();
        let (main, bar) = root.split_horizontally(w - px(62.0));
        let (nx, ny) = (self.x.len(), self.y.len());
        let norm = |v: f64| if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
        let mut chart = ChartBuilder::on(&main)
            .caption(&self.title, font(11.0))
            .margin(px(6.0))
            .x_label_area_size(px(30.0))
            .y_label_area_size(px(44.0))
            .build_cartesian_2d((0..nx as i32 - 1).into_segmented(), (0..ny as i32 - 1).into_segmented())?;
        let (xs, ys) = (self.x.clone(), self.y.clone());
        // Integer ranges are inclusive: 0..n-1 holds the n cells.
        let label = |vals: &[f64], v: &SegmentValue<i32>| match v {
            SegmentValue::CenterOf(i) if *i >= 0 && (*i as usize) < vals.len() => tick(vals[*i as usize]),
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .x_labels(nx + 1)
            .y_labels(ny + 1)
            .x_label_formatter(&|v| label(&xs, v))
            .y_label_formatter(&|v| label(&ys, v))
            .label_style(font(8.0))
            .axis_desc_style(font(9.0))
            .draw()?;
        let cell = |i: usize, j: usize| {
            let (i, j) = (i as i32, j as i32);
            [(SegmentValue::Exact(i), SegmentValue::Exact(j)), (SegmentValue::Exact(i + 1), SegmentValue::Exact(j + 1))]
        };
        for (j, row) in self.z.iter().enumerate() {
            for (i, v) in row.iter().enumerate() {
                let colour = if v.is_finite() { viridis(norm(*v)) } else { RGBColor(200, 200, 200) };
                chart.draw_series(std::iter::once(Rectangle::new(cell(i, j), colour.filled())))?;
                let t = &self.text[j][i];
                if !t.is_empty() {
                    // Light text on the dark end of the map, dark on the light end.
                    let ink = if v.is_finite() && norm(*v) < 0.6 { WHITE } else { BLACK };
                    let style = font(7.5).color(&ink).pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                    chart.draw_series(std::iter::once(Text::new(
                        t.clone(),
                        (SegmentValue::CenterOf(i as i32), SegmentValue::CenterOf(j as i32)),
                        style,
                    )))?;
                }
            }
        }
        for (i, j, o) in &self.outlines {
            if *i >= nx || *j >= ny {
                continue;
            }
            let (c, wdt) = match o {
                Outline::Current => (PALETTE[0], px(2.5).max(2)),
                Outline::Recommended => (PALETTE[2], px(2.0).max(2)),
            };
            chart.draw_series(std::iter::once(Rectangle::new(cell(*i, *j), c.stroke_width(wdt))))?;
        }
        // The colour bar: 64 steps from lo to hi, labelled with the value's unit.
        let span = if hi > lo { hi - lo } else { 1.0 };
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(px(24.0))
            .margin_bottom(px(36.0))
            .margin_right(px(4.0))
            .y_label_area_size(px(34.0))
            .set_label_area_size(LabelAreaPosition::Left, 0)
            .set_label_area_size(LabelAreaPosition::Right, px(34.0))
            .build_cartesian_2d(0.0..1.0, lo..lo + span)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(&self.z_label)
            .y_labels(5)
            .label_style(font(7.0))
            .axis_desc_style(font(8.0))
            .draw()?;
        let steps = 64;
        cb.draw_series((0..steps).map(|s| {
            let (a, b) = (lo + span * s as f64 / steps as f64, lo + span * (s + 1) as f64 / steps as f64);
            Rectangle::new([(0.0, a), (1.0, b)], viridis(f64::from(s) / f64::from(steps - 1)).filled())
        }))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The map's ends and middle are viridis' published colours (#440154, #fde725, #21918c); a 2 × 3 map with a missing cell and both outlines writes an SVG with every cell
    /// text and the axis labels, and a PNG of the scaled size; an all-NaN map is refused.
    #[test]
    fn heat_maps_colour_their_cells_and_label_them() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(0.5), RGBColor(33, 145, 140));
        let dir = std::env::temp_dir().join(format!("propel-heat-{}", std::process::id()));
        let map = HeatMap {
            title: "S01: objective".into(),
            x_label: "lever length (m)".into(),
            y_label: "gear ratio G".into(),
            z_label: "objective (J/m)".into(),
            x: vec![0.33, 0.38, 0.43],
            y: vec![1.0, 1.5],
            z: vec![vec![410.0, 400.0, f64::NAN], vec![420.0, 390.5, 450.0]],
            text: vec![
                vec!["410±5".into(), "400±4".into(), "invalid".into()],
                vec!["420±6".into(), "391±3".into(), "450±9".into()],
            ],
            outlines: vec![(1, 0, Outline::Current), (1, 1, Outline::Recommended)],
            width: Width::Single,
        };
        let out = map.write_scaled(&dir.join("heat"), 2).unwrap();
        let svg = std::fs::read_to_string(&out[0]).unwrap();
        for t in ["410±5", "391±3", "invalid", "lever length (m)", "gear ratio G", "objective (J/m)", "0.38", "1.5"] {
            assert!(svg.contains(t), "SVG lacks {t}");
        }
        // Six cells + 64 colour-bar steps + 2 outlines are rectangles (plus the frames).
        assert!(svg.matches("<rect").count() >= 6 + 64 + 2, "{}", svg.matches("<rect").count());
        let png = std::fs::read(&out[1]).unwrap();
        let w = u32::from_be_bytes([png[16], png[17], png[18], png[19]]);
        assert_eq!(w, 2 * 356);
        // One row is a map too.
        let row = HeatMap {
            y: vec![1.0],
            z: vec![vec![1.0, 2.0, 3.0]],
            text: vec![vec!["a".into(), "b".into(), "c".into()]],
            outlines: vec![],
            ..map.clone()
        };
        assert!(row.write_scaled(&dir.join("row"), 1).is_ok());
        let empty = HeatMap { z: vec![vec![f64::NAN; 3]; 2], ..map };
        assert!(
            matches!(empty.write_scaled(&dir.join("none"), 1), Err(ReportError::NoData(t)) if t == "S01: objective")
        );
        assert!(!dir.join("none.svg").exists());
        std::fs::remove_dir_all(&dir).ok();
    }
}
