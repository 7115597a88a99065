//! The paper's Fig. 5 as propel draws it: the lever angle **over time** (not only over the
//! normalised cycle), in the paper's sign convention ([`crate::paper::paper_lever_deg`]: degrees,
//! positive = handle tilted backward), beside the paper's simulated range (−5°…55°) or beside the
//! measured motion.
//!
//! * [`paper_scenario_figure`]: each subject's best motion of the `paper` scenario over its
//!   replay, with the paper's range as two dashed lines;
//! * [`measured_scenario_figure`]: each subject's simulated mean cycle of the `measured` scenario
//!   against time since push onset (its normalised mean curve stretched to its own mean cycle
//!   time), beside the measured mean ± SD (the group's mean curve over subjects stretched to the
//!   measured mean cycle time, with the mean over subjects of their cycle SDs as the band).

use super::plot::{LineFigure, Series, Width};
use crate::paper;
use crate::series::TimeSeries;

/// A mean lever-angle cycle (propel's convention, rad) on a percent grid with its mean cycle time.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanCycle {
    /// 0..100 %.
    pub percent: Vec<f64>,
    pub mean_rad: Vec<f64>,
    pub sd_rad: Vec<f64>,
    /// Mean cycle time, s.
    pub cycle_time_s: f64,
}

impl MeanCycle {
    /// Time since push onset of each grid point, s.
    fn time_s(&self) -> Vec<f64> {
        self.percent.iter().map(|p| p / 100.0 * self.cycle_time_s).collect()
    }
}

fn deg(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| paper::paper_lever_deg(x)).collect()
}

/// Palette index of the paper's reference lines (black is the measured motion, 1.. the subjects or
/// scenarios).
const PAPER_COLOUR: usize = 6;

/// A horizontal dashed line at `y_deg` over [x0, x1] (sampled densely so it dashes), labelled.
fn level(label: String, x0: f64, x1: f64, y_deg: f64) -> Series {
    let n = 200;
    let x: Vec<f64> = (0..=n).map(|i| x0 + (x1 - x0) * i as f64 / n as f64).collect();
    Series::reference(label, x, vec![y_deg; n + 1], PAPER_COLOUR)
}

/// The `paper` scenario's lever angle over time per subject (`(label, trajectory)`, channel
/// `lever_angle_r` rad), with the paper's Fig. 5 range. A trajectory without a finite lever
/// angle is left out; None when none is left.
pub fn paper_scenario_figure(subjects: &[(String, &TimeSeries)], title: &str) -> Option<LineFigure> {
    let mut series = Vec::new();
    let mut t_end: f64 = 0.0;
    for (k, (label, ts)) in subjects.iter().enumerate() {
        let Some(a) = ts.scalar("lever_angle_r").filter(|a| a.iter().any(|v| v.is_finite())) else { continue };
        let t: Vec<f64> = (0..a.len()).map(|i| ts.start_s + i as f64 / ts.rate_hz).collect();
        t_end = t_end.max(t.last().copied().unwrap_or(0.0));
        series.push(Series::line(label.clone(), t, deg(a), k + 1));
    }
    if series.is_empty() {
        return None;
    }
    let [lo, hi] = paper::SIM_LEVER_RANGE_DEG;
    series.push(level(format!("paper Fig. 5 range ({lo}° to {hi}°)"), 0.0, t_end, lo));
    series.push(level(String::new(), 0.0, t_end, hi));
    Some(LineFigure {
        title: title.into(),
        x_label: "time (s)".into(),
        y_label: "lever angle (°, positive = backward)".into(),
        series,
        width: Width::Double,
        log_y: false,
    })
}

/// The `measured` scenario's simulated mean cycle per subject against time since push onset,
/// beside `measured` (mean ± SD, band) and the paper's measured cycle time as a marker line.
/// A cycle without a finite cycle time or mean curve is left out; None when nothing is left.
pub fn measured_scenario_figure(
    simulated: &[(String, MeanCycle)],
    measured: Option<&MeanCycle>,
    title: &str,
) -> Option<LineFigure> {
    let mut series = Vec::new();
    if let Some(m) = measured.filter(|m| m.cycle_time_s.is_finite() && m.mean_rad.iter().any(|v| v.is_finite())) {
        let y = deg(&m.mean_rad);
        let sd_deg: Vec<f64> = m.sd_rad.iter().map(|s| s.to_degrees()).collect();
        let mut s =
            Series::line(format!("measured mean ± SD ({:.2} s cycle)", m.cycle_time_s), m.time_s(), y.clone(), 0);
        s.band = Some((
            y.iter().zip(&sd_deg).map(|(a, b)| a - b).collect(),
            y.iter().zip(&sd_deg).map(|(a, b)| a + b).collect(),
        ));
        series.push(s);
    }
    for (k, (label, c)) in simulated.iter().enumerate() {
        if !c.cycle_time_s.is_finite() || c.mean_rad.iter().all(|v| !v.is_finite()) {
            continue;
        }
        series.push(Series::line(
            format!("{label} simulated ({:.2} s cycle)", c.cycle_time_s),
            c.time_s(),
            deg(&c.mean_rad),
            k + 1,
        ));
    }
    if series.is_empty() {
        return None;
    }
    Some(LineFigure {
        title: title.into(),
        x_label: "time since push onset (s)".into(),
        y_label: "lever angle (°, positive = backward)".into(),
        series,
        width: Width::Double,
        log_y: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::{Channel, ChannelKind};

    #[test]
    fn figures_use_the_paper_sign_and_real_time() {
        let n = 301;
        // propel θ = −0.5 rad (handle back) .. +0.1 rad over 3 s at 100 Hz
        let a: Vec<f64> = (0..n).map(|i| -0.5 + 0.6 * (i as f64 / 300.0)).collect();
        let mut ts = TimeSeries::new("sim", 100.0, 0.0, n);
        ts.push(Channel::scalar("lever_angle_r", ChannelKind::Angle, "rad", "rad", a));
        let f = paper_scenario_figure(&[("S01".into(), &ts)], "t").unwrap();
        let s = &f.series[0];
        assert!((s.x[300] - 3.0).abs() < 1e-12);
        assert!((s.y[0] - 0.5f64.to_degrees()).abs() < 1e-9, "backward is positive");
        assert!(f.series[1].y.iter().all(|&v| v == -5.0) && f.series[2].y.iter().all(|&v| v == 55.0));
        let c = MeanCycle {
            percent: vec![0.0, 50.0, 100.0],
            mean_rad: vec![0.1; 3],
            sd_rad: vec![0.01; 3],
            cycle_time_s: 0.9,
        };
        let g = measured_scenario_figure(&[("S01".into(), c.clone())], Some(&c), "m").unwrap();
        assert_eq!(g.series[0].x, vec![0.0, 0.45, 0.9]);
        let (lo, hi) = g.series[0].band.as_ref().unwrap();
        assert!((hi[0] - lo[0] - 2.0 * 0.01f64.to_degrees()).abs() < 1e-9);
    }
}
