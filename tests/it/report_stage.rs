//! The reports on the small generated sample (2 subjects), end to end: every figure is a
//! well-formed SVG with drawn data and a PNG of the right size; the HTML pages reference only files
//! that exist; the group report holds Table 1 and the cycle statistics beside the paper's values;
//! the OpenSim exports load with OpenSim's Python API and give back the joint angles and torques of
//! the Parquet outputs; playback.mcap reads back with the Python `mcap` package, every message
//! validates against the Foxglove JSON schemas (npm @foxglove/schemas) and its markers and joint
//! angles are the measured ones; a change of a report option reruns only the report. The same
//! run's Parquet outputs are read back with pandas and pyarrow (pyarrow_readback).

use crate::util::{foxglove_schemas, pipeline, python_with, sample_project, text};
use propel::series::Samples;
use std::path::Path;
use std::process::Command;

const JOINTS: [&str; 7] =
    ["shoulder_elv_plane", "shoulder_elv", "shoulder_rot", "elbow_flex", "pro_sup", "wrist_flex", "wrist_dev"];

/// The `src` and `href` targets of an HTML page.
fn references(html: &str) -> Vec<String> {
    let mut refs = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for part in html.split(attr).skip(1) {
            refs.push(part.split('"').next().unwrap().to_string());
        }
    }
    refs
}

/// A figure pair: well-formed SVG, PNG of `scale` × the SVG width; returns the SVG. What it
/// draws is checked by [`Marks`] per figure.
fn check_figure(dir: &Path, stem: &str, scale: u32) -> String {
    let svg =
        std::fs::read_to_string(dir.join(format!("figures/{stem}.svg"))).unwrap_or_else(|e| panic!("{stem}: {e}"));
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{stem}.svg");
    let width: u32 = svg.split("width=\"").nth(1).and_then(|s| s.split('"').next()).unwrap().parse().unwrap();
    let png = std::fs::read(dir.join(format!("figures/{stem}.png"))).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
    let w = u32::from_be_bytes([png[16], png[17], png[18], png[19]]);
    assert_eq!(w, scale * width, "{stem}.png width");
    assert!(png.len() > 5000, "{stem}.png is {} bytes", png.len());
    svg
}

/// The report's palette (src/report/plot.rs PALETTE, Okabe–Ito) as the SVG writes it; the axes,
/// ticks and frames are black (width 1) or grey, so data is told apart by colour, stroke width and
/// number of points.
const BLACK: &str = "#000000";
const BLUE: &str = "#0072B2";
const VERMILION: &str = "#D55E00";
const GREEN: &str = "#009E73";

/// One SVG element: its tag and attributes.
struct Mark {
    tag: String,
    attrs: Vec<(String, String)>,
}

impl Mark {
    fn get(&self, k: &str) -> &str {
        self.attrs.iter().find(|(a, _)| a == k).map_or("", |(_, v)| v.as_str())
    }
    fn points(&self) -> Vec<(f64, f64)> {
        self.get("points")
            .split_whitespace()
            .filter_map(|c| c.split_once(',').map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap())))
            .collect()
    }
    fn width(&self) -> f64 {
        self.get("stroke-width").parse().unwrap_or(0.0)
    }
}

/// The drawn elements of a figure's SVG, by what they show.
struct Marks {
    stem: String,
    all: Vec<Mark>,
}

impl Marks {
    fn new(stem: &str, svg: &str) -> Marks {
        let all = svg
            .split('<')
            .skip(1)
            .filter_map(|el| {
                let el = el.split('>').next()?;
                let tag = el.split_whitespace().next()?.to_string();
                let attrs = el
                    .split('"')
                    .collect::<Vec<_>>()
                    .chunks(2)
                    .filter(|c| c.len() == 2)
                    .map(|c| {
                        (c[0].trim().trim_end_matches('=').rsplit(' ').next().unwrap().to_string(), c[1].to_string())
                    })
                    .collect();
                Some(Mark { tag, attrs })
            })
            .collect();
        Marks { stem: stem.into(), all }
    }
    fn lines(&self, colour: &str) -> impl Iterator<Item = &Mark> {
        self.all.iter().filter(move |m| m.tag == "polyline" && m.get("stroke") == colour)
    }
    /// Points of the data lines in `colour`, summed over the dashes of a dashed line: thin
    /// polylines (1 px; the legend's sample is 2 px wide). Not for black, the axes' colour.
    fn line_points(&self, colour: &str) -> usize {
        assert_ne!(colour, BLACK, "dashes are told from the axes by colour");
        self.lines(colour).filter(|m| m.width() == 1.0).map(|m| m.points().len()).sum()
    }
    /// Points of the longest thin (1 px) polyline in `colour`; axes and ticks have 2.
    fn longest_line(&self, colour: &str) -> usize {
        self.lines(colour).filter(|m| m.width() == 1.0).map(|m| m.points().len()).max().unwrap_or(0)
    }
    /// Points of the largest translucent band (filled polygon) in `colour`.
    fn band_points(&self, colour: &str) -> usize {
        self.all
            .iter()
            .filter(|m| m.tag == "polygon" && m.get("fill") == colour)
            .map(|m| m.points().len())
            .max()
            .unwrap_or(0)
    }
    /// Filled circles in `colour`.
    fn circles(&self, colour: &str) -> usize {
        self.all.iter().filter(|m| m.tag == "circle" && m.get("fill") == colour).count()
    }
    /// Thick horizontal bars in `colour` (range figures: bars are > 1 px, whiskers and axes 1 px),
    /// the legend's sample included.
    fn bars(&self, colour: &str) -> usize {
        self.lines(colour)
            .filter(|m| m.width() > 1.0)
            .filter(|m| {
                let p = m.points();
                p.len() == 2 && p[0].1 == p[1].1 && p[0].0 != p[1].0
            })
            .count()
    }
    /// A solid data line of at least `n` points in `colour`, with a band when `band`.
    fn solid(&self, colour: &str, n: usize, band: bool) {
        let got = self.longest_line(colour);
        assert!(got >= n, "{}: a {colour} line of {got} points, {n} expected", self.stem);
        if band {
            let b = self.band_points(colour);
            assert!(b >= 2 * n, "{}: a {colour} band of {b} points, {} expected", self.stem, 2 * n);
        }
    }
    /// A dashed data line: at least `n` points over its dashes in `colour`.
    fn dashed(&self, colour: &str, n: usize) {
        let got = self.line_points(colour);
        assert!(got >= n, "{}: {got} points of dashed {colour} line, {n} expected", self.stem);
    }
    /// `n` bars in `colour` (one per category with data) besides the legend's.
    fn bar_series(&self, colour: &str, n: usize) {
        let got = self.bars(colour);
        assert!(got > n, "{}: {got} {colour} bars (legend included), {n} data bars expected", self.stem);
    }
}

/// Finite values of a float column.
fn finite(t: &propel::tables::Table, col: &str) -> usize {
    t.floats(col).unwrap_or_else(|| panic!("no {col}")).iter().filter(|v| v.is_finite()).count()
}

/// What each subject figure must draw, from the stage outputs it is drawn from (counts, not the
/// figure code's own values): every series as its own marks, apart from the axes.
fn check_subject_marks(d: &Path, s: &str, figs: &[String]) {
    let dir = d.join("reports").join(s);
    let cfg = propel::config::Config::load(&d.join("pipeline.toml")).unwrap();
    let subject = cfg.subject(s).unwrap();
    let marks = |f: &str| Marks::new(f, &check_figure(&dir, f, 3));
    let points = cfg.report.curve_points;
    for f in figs {
        let m = marks(f);
        match f.as_str() {
            // Measured mean (black, band) and the simulated mean (vermilion, dashed) over the cycle.
            "lever_angle" => {
                m.solid(BLACK, points, true);
                m.dashed(VERMILION, points / 3);
            }
            // Right arm solid blue and left arm dashed vermilion, each with its band.
            j if j.starts_with("joint_") => {
                m.solid(BLUE, points, true);
                m.dashed(VERMILION, points / 3);
                assert!(m.band_points(VERMILION) >= 2 * points, "{f}: left arm band");
            }
            // The measured trial (black) and both scenarios' best motions (blue: paper,
            // vermilion: measured) over their replay at 100 Hz.
            "lever_time" => {
                let n = (cfg.optimize.replay_s * 100.0) as usize;
                m.solid(BLACK, n / 2, false);
                m.solid(BLUE, n, false);
                m.solid(VERMILION, n, false);
            }
            // One best-so-far line per scenario, algorithm and start: paper GA, measured GA and
            // CMA-ES, each over its generations.
            "convergence" => {
                for c in [BLUE, VERMILION, GREEN] {
                    m.solid(c, 3, false);
                }
            }
            // Per propulsion trial its cycles as points in its colour (the paper's value is a
            // reference line, not counted).
            "cycle_time" | "push_share" => {
                for (k, t) in subject.propulsion_trials().enumerate() {
                    let c = propel::tables::Table::read_parquet(
                        &d.join(format!("derived/{s}/cycles/{}.cycles.parquet", t.name)),
                    )
                    .unwrap();
                    let n = finite(&c, if f == "cycle_time" { "cycle_time_s" } else { "push_percent" });
                    let colour = [BLUE, VERMILION, GREEN][k];
                    assert!(n >= 2, "{s} {}: {n} cycles", t.name);
                    assert_eq!(m.circles(colour), n, "{f}: {colour} points of trial {}", t.name);
                    m.solid(colour, n, false);
                }
            }
            // Per arm one bar per joint of the part (its torque range), and the paper's (black).
            "torque_ranges_shoulder" | "torque_ranges_distal" => {
                let n = if f.ends_with("shoulder") { 3 } else { 4 };
                for c in [BLUE, VERMILION, BLACK] {
                    m.bar_series(c, n);
                }
            }
            // Per marker trial one bar per marker with a residual.
            "marker_residuals" => {
                for (k, t) in subject.marker_trials().enumerate() {
                    let r: serde_json::Value = serde_json::from_slice(
                        &std::fs::read(d.join(format!("derived/{s}/ik/{}.report.json", t.name))).unwrap(),
                    )
                    .unwrap();
                    let n = r["markers"]
                        .as_object()
                        .unwrap()
                        .values()
                        .filter(|x| x["rms_residual_m"].as_f64().is_some_and(|v| v > 0.0))
                        .count();
                    assert!(n >= 10, "{s} {}: {n} markers", t.name);
                    m.bar_series([BLUE, VERMILION, GREEN][k], n);
                }
            }
            // The tuning figure over lever length: the valid settings' mean line with a point
            // each (blue), the current chair's square (black, legend included).
            "tuning" => {
                let t =
                    propel::tables::Table::read_parquet(&d.join(format!("derived/{s}/tune/settings.parquet"))).unwrap();
                let valid = t.floats("valid").unwrap().iter().filter(|v| **v == 1.0).count();
                assert!(valid >= 2, "{s}: {valid} valid settings");
                assert_eq!(m.circles(BLUE), valid, "{f}: one point per valid setting");
                m.solid(BLUE, valid, false);
                let squares = m
                    .all
                    .iter()
                    .filter(|e| e.tag == "rect" && e.get("stroke") == BLACK && e.get("width") == "8")
                    .count();
                assert!(squares >= 2, "{f}: {squares} current-chair squares");
            }
            other => panic!("{other}: no check of its marks"),
        }
    }
}

fn check_page(dir: &Path, min_refs: usize) -> String {
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert!(!html.contains("http://") && !html.contains("https://") && !html.contains("<script"), "self-contained");
    let refs = references(&html);
    assert!(refs.len() >= min_refs, "{refs:?}");
    for r in &refs {
        assert!(dir.join(r).is_file(), "{} references {r}, which does not exist", dir.display());
    }
    html
}

fn scalars(ts: &propel::series::TimeSeries, name: &str) -> Vec<f64> {
    match &ts.channel(name).unwrap_or_else(|| panic!("no {name}")).samples {
        Samples::Scalar(v) => v.clone(),
        Samples::Point(_) => panic!("{name}: scalar expected"),
    }
}

fn json_f64(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

#[test]
fn reports_exports_and_playback_of_the_sample() {
    let d = sample_project("report");
    let o = pipeline(&d, &["run"]);
    assert!(o.status.success(), "{}", text(&o));
    // Every Parquet output reads with pandas and pyarrow alike (checked on this run, not a second).
    let t = std::time::Instant::now();
    crate::pyarrow_readback::pandas_and_pyarrow_read_every_output(&d, &["S01", "S02"]);
    eprintln!("pandas/pyarrow read-back of derived/: {:.1} s", t.elapsed().as_secs_f64());
    let subject_figs: Vec<String> = ["lever_angle", "lever_time", "convergence", "tuning", "torque_ranges_shoulder"]
        .into_iter()
        .chain(["torque_ranges_distal", "cycle_time", "push_share", "marker_residuals"])
        .map(String::from)
        .chain(JOINTS.iter().map(|j| format!("joint_{j}")))
        .collect();
    for s in ["S01", "S02"] {
        let dir = d.join("reports").join(s);
        check_page(&dir, subject_figs.len() + 5);
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        for f in &subject_figs {
            assert!(md.contains(&format!("figures/{f}.svg")), "{s}: report.md lacks {f}");
        }
        check_subject_marks(&d, s, &subject_figs);
        // Every series of the shipped sample has data: no caption names one left out.
        assert!(!md.contains("Not drawn"), "{s}: {md}");
    }

    // The tuning figure: the verdict of recommendation.json on the page, the current chair marked,
    // and one vertical error bar (mean ± SD over replicates) per setting with a spread.
    for s in ["S01", "S02"] {
        let dir = d.join("reports").join(s);
        let rec: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join(format!("derived/{s}/tune/recommendation.json"))).unwrap())
                .unwrap();
        let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
        assert!(html.contains(rec["verdict_text"].as_str().unwrap()), "{s}: the page lacks the verdict");
        let svg = std::fs::read_to_string(dir.join("figures/tuning.svg")).unwrap();
        assert!(svg.contains("current chair"), "{s}: the current chair is not marked");
        let t = propel::tables::Table::read_parquet(&d.join(format!("derived/{s}/tune/settings.parquet"))).unwrap();
        // Valid settings at their objective (blue), failed ones at their criterion I (orange).
        let (valid, sd, i_sd) =
            (t.floats("valid").unwrap(), t.floats("objective_sd").unwrap(), t.floats("criterion_sd").unwrap());
        let want = (0..valid.len()).filter(|&i| if valid[i] == 1.0 { sd[i] > 0.0 } else { i_sd[i] > 0.0 }).count();
        assert!(want >= 2, "{s}: spreads {sd:?} {i_sd:?}");
        let bars = svg
            .split("<polyline")
            .skip(1)
            .filter(|p| p.contains("stroke=\"#0072B2\"") || p.contains("stroke=\"#E69F00\""))
            .filter_map(|p| p.split("points=\"").nth(1).and_then(|q| q.split('"').next()))
            .filter(|pts| {
                let xy: Vec<(f64, f64)> = pts
                    .split_whitespace()
                    .filter_map(|c| c.split_once(',').map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap())))
                    .collect();
                // A vertical segment (the caps are horizontal); a bar shorter than a pixel is a point.
                xy.len() == 2 && xy[0].0 == xy[1].0
            })
            .count();
        assert!(bars >= want, "{s}: {bars} error bars for {want} settings with a spread");
    }

    // The group report: Table 1 and the cycle statistics beside the paper's values.
    let g = d.join("reports/group");
    let html = check_page(&g, 8);
    let n_sub = 2;
    for f in ["table1_shoulder", "table1_distal", "cycle_time", "push_share", "fig5_paper", "fig5_measured"] {
        let m = Marks::new(f, &check_figure(&g, f, 3));
        match f {
            // Per arm one bar per joint (mean over subjects), and the paper's (black).
            "table1_shoulder" | "table1_distal" => {
                let n = if f.ends_with("shoulder") { 3 } else { 4 };
                for c in [BLUE, VERMILION, BLACK] {
                    m.bar_series(c, n);
                }
            }
            // A point per subject (blue) and the group's (vermilion), each with the legend's.
            "cycle_time" | "push_share" => {
                assert_eq!(m.circles(BLUE), n_sub + 1, "{f}: subject points");
                assert_eq!(m.circles(VERMILION), 2, "{f}: group point");
            }
            // Each subject's paper-scenario best motion over its replay (100 Hz).
            "fig5_paper" => {
                let cfg = propel::config::Config::load(&d.join("pipeline.toml")).unwrap();
                let n = (cfg.optimize.replay_s * 100.0) as usize;
                m.solid(BLUE, n, false);
                m.solid(VERMILION, n, false);
            }
            // The measured group mean with its band (black) and each subject's simulated mean cycle.
            _ => {
                m.solid(BLACK, 101, true);
                m.solid(BLUE, 101, false);
                m.solid(VERMILION, 101, false);
            }
        }
    }
    assert!(!html.contains("Not drawn"), "the group report left a series out");
    for needle in [
        "Shoulder elevation (shoulder_elv)",
        "-143.0 ± 27.0 ~ 83.0 ± 17.0",
        "cycle_time_s",
        "47.4",
        "Virtual wheelchair fitting per subject",
    ] {
        assert!(html.contains(needle), "group page lacks {needle}");
    }
    assert!(html.contains("href=\"../S01/index.html\"") && html.contains("href=\"../S02/index.html\""));
    // The page's cycle time is the group table's.
    let cs = propel::tables::Table::read_parquet(&d.join("derived/group/cycle_stats.parquet")).unwrap();
    let row = cs.texts("metric").unwrap().iter().position(|m| m == "cycle_time_s").unwrap();
    let (m, sd) = (cs.floats("mean").unwrap()[row], cs.floats("sd").unwrap()[row]);
    assert!(html.contains(&format!("Cycle time {m:.3} ± {sd:.3} s (paper 0.9 s)")), "{html}");

    // OpenSim reads the exports back: the IK angles in degrees, the ID torques in N·m.
    let py = python_with(&[("opensim", "opensim"), ("mcap", "mcap"), ("jsonschema", "jsonschema")]);
    let exports = d.join("reports/S01/exports");
    let files = ["propulsion_ik.mot", "propulsion_id.sto", "simulated_ik.mot"].map(|f| exports.join(f));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_opensim.py");
    let o = Command::new(&py).current_dir(&d).arg(&script).args(&files).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let read = |p: &str| propel::parquet_io::read_timeseries(&d.join(p)).unwrap();
    for (file, parquet, prefix, suffix, deg) in [
        (&files[0], "derived/S01/ik/propulsion.parquet", "q.", "", true),
        (&files[1], "derived/S01/id/propulsion.parquet", "tau.", "_moment", false),
        (&files[2], "derived/S01/optimize/measured/best_motion.parquet", "q.", "", true),
    ] {
        let t = &v[file.to_str().unwrap()];
        let ts = read(parquet);
        let times = t["times"].as_array().unwrap();
        assert_eq!(times.len(), ts.len, "{}", file.display());
        assert_eq!(t["in_degrees"], if deg { "yes" } else { "no" });
        // OpenSim's legacy Storage reader stops after the first row holding a NaN (a gap).
        let rows = t["rows"].as_array().unwrap();
        let first_gap = rows.iter().position(|r| r.as_array().unwrap().iter().any(|x| x.is_null()));
        assert_eq!(t["storage_rows"].as_u64(), Some(first_gap.map_or(ts.len, |i| i + 1) as u64), "{}", file.display());
        assert_eq!(t["storage_in_degrees"].as_bool(), Some(deg));
        let labels: Vec<&str> = t["labels"].as_array().unwrap().iter().map(|l| l.as_str().unwrap()).collect();
        assert_eq!(labels.len(), 14, "{labels:?}");
        for (j, label) in labels.iter().enumerate() {
            let joint = label.strip_suffix(suffix).unwrap();
            let x = scalars(&ts, &format!("{prefix}{joint}"));
            for (i, row) in t["rows"].as_array().unwrap().iter().enumerate() {
                assert!((json_f64(&times[i]) - ts.time(i)).abs() < 1e-9);
                let want = if deg { x[i].to_degrees() } else { x[i] };
                let got = &row[j];
                if want.is_nan() {
                    assert!(got.is_null(), "{label} row {i}: {got} for NaN");
                } else {
                    assert!((json_f64(got) - want).abs() <= 1e-9 * want.abs().max(1.0), "{label} row {i}");
                }
            }
        }
    }

    // The playback file: read back with `mcap`, every message valid against the Foxglove schemas.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_playback.py");
    let mcap = d.join("derived/S01/playback.mcap");
    let o = Command::new(&py).arg(&script).arg(&mcap).arg(foxglove_schemas()).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let topics = &v["topics"];
    let trial = read("derived/S01/preprocess/propulsion.parquet");
    let frames = (trial.duration_s() * 25.0).floor() as u64 + 1;
    let sim = read("derived/S01/optimize/measured/best_motion.parquet");
    let sim_frames = (sim.duration_s() * 25.0).floor() as u64 + 1;
    for (topic, schema, n) in [
        ("/tf", "foxglove.FrameTransform", 1),
        ("/measured/propulsion/scene", "foxglove.SceneUpdate", frames),
        ("/measured/propulsion/joint_angles", "propel.JointAngles", frames),
        ("/simulated/scene", "foxglove.SceneUpdate", sim_frames),
        ("/simulated/joint_angles", "propel.JointAngles", sim_frames),
    ] {
        assert_eq!(topics[topic]["schema"], schema, "{topic}");
        assert_eq!(topics[topic]["messages"].as_u64(), Some(n), "{topic}");
    }
    assert_eq!(v["metadata"]["propel"]["subject"], "S01");
    // First measured frame (t = trial start): its marker spheres are the measured markers (0.1 mm).
    let first = &v["first"]["/measured/propulsion/scene"]["message"]["entities"];
    let markers = first.as_array().unwrap().iter().find(|e| e["id"] == "markers").unwrap();
    let spheres = markers["spheres"].as_array().unwrap();
    let measured: Vec<[f64; 3]> = trial
        .channels
        .iter()
        .filter(|c| c.kind == propel::series::ChannelKind::Marker)
        .filter_map(|c| match &c.samples {
            Samples::Point(p) => Some(p[0]),
            Samples::Scalar(_) => None,
        })
        .filter(|p| p.iter().all(|x| x.is_finite()))
        .collect();
    assert_eq!(spheres.len(), measured.len());
    for (s, m) in spheres.iter().zip(&measured) {
        let p = &s["pose"]["position"];
        let got = [json_f64(&p["x"]), json_f64(&p["y"]), json_f64(&p["z"])];
        assert!(got.iter().zip(m).all(|(a, b)| (a - b).abs() <= 0.51e-4), "{got:?} vs {m:?}");
    }
    let ik = read("derived/S01/ik/propulsion.parquet");
    let angles = &v["first"]["/measured/propulsion/joint_angles"]["message"]["angles_rad"];
    for j in JOINTS {
        let q0 = scalars(&ik, &format!("q.{j}_r"))[0];
        let got = &angles[format!("{j}_r")];
        assert!(if q0.is_nan() { got.is_null() } else { (json_f64(got) - q0).abs() < 1e-12 }, "{j}: {got} vs {q0}");
    }

    // Changing only a report option reruns only the report stage (and the group report).
    let before = std::fs::read(d.join("reports/S01/figures/lever_angle.svg")).unwrap();
    let cfg = d.join("pipeline.toml");
    let toml = std::fs::read_to_string(&cfg).unwrap();
    assert!(toml.contains("\nband_sd = 1.0 "), "the sample's [report] section");
    std::fs::write(&cfg, toml.replace("\nband_sd = 1.0 ", "\nband_sd = 2.0 ")).unwrap();
    let o = pipeline(&d, &["run"]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    let done: Vec<&str> = out.lines().filter(|l| l.contains(" done: ") && !l.starts_with("group ")).collect();
    assert_eq!(done.len(), 2, "{out}");
    assert!(done.iter().all(|l| l.split_whitespace().nth(1) == Some("report")), "{out}");
    // The group tables are fresh; the group report is redrawn.
    let group: Vec<&str> = out.lines().filter(|l| l.starts_with("group ")).collect();
    assert!(group.iter().any(|l| l.split_whitespace().collect::<Vec<_>>() == ["group", "group", "fresh"]), "{out}");
    assert!(group.iter().any(|l| l.contains("group_report") && l.contains("done: group report:")), "{out}");
    assert_eq!(group.len(), 2, "{out}");
    assert_ne!(std::fs::read(d.join("reports/S01/figures/lever_angle.svg")).unwrap(), before, "band redrawn");
    assert!(std::fs::read_to_string(d.join("reports/S01/report.md")).unwrap().contains("± 2 SD"));
    // Nothing changed: nothing runs.
    let o = pipeline(&d, &["run"]);
    let out = text(&o);
    assert!(out.contains("everything is fresh") && !out.contains(" done: "), "{out}");
    assert!(
        out.lines().any(|l| l.split_whitespace().collect::<Vec<_>>() == ["group", "group_report", "fresh"]),
        "{out}"
    );
}
