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

/// A figure pair: well-formed SVG with data marks, PNG of `scale` × the SVG width.
fn check_figure(dir: &Path, stem: &str, scale: u32) {
    let svg =
        std::fs::read_to_string(dir.join(format!("figures/{stem}.svg"))).unwrap_or_else(|e| panic!("{stem}: {e}"));
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{stem}.svg");
    let width: u32 = svg.split("width=\"").nth(1).and_then(|s| s.split('"').next()).unwrap().parse().unwrap();
    // Drawn data: polylines (lines, bars) or circles (points) beyond the axes' own lines.
    let marks = svg.matches("<polyline").count() + svg.matches("<circle").count();
    assert!(marks >= 1, "{stem}.svg has no data marks");
    let png = std::fs::read(dir.join(format!("figures/{stem}.png"))).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
    let w = u32::from_be_bytes([png[16], png[17], png[18], png[19]]);
    assert_eq!(w, scale * width, "{stem}.png width");
    assert!(png.len() > 5000, "{stem}.png is {} bytes", png.len());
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
    let subject_figs: Vec<String> = ["lever_angle", "convergence", "tuning", "torque_ranges_shoulder"]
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
            check_figure(&dir, f, 3);
        }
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
    for f in ["table1_shoulder", "table1_distal", "cycle_time", "push_share"] {
        check_figure(&g, f, 3);
    }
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
