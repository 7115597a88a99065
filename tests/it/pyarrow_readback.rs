//! Parquet written by propel reads back in Python with pyarrow with the same values
//! and the units metadata; every Parquet output of a `pipeline run` of the sample reads with
//! pandas and pyarrow alike (tests/python/check_parquet.py, called by report_stage's run).
//! Python comes from PROPEL_PYTHON (set by .ci/run to a venv with pyarrow and pandas), else
//! target/pyenv (created here with pip when missing).

use propel::series::{Channel, ChannelKind, Event, TimeSeries};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn python_with_pyarrow() -> PathBuf {
    crate::util::python_with(&[("pyarrow", "pyarrow>=15")])
}

#[test]
fn pyarrow_reads_values_and_units() {
    let mut ts = TimeSeries::new("markers", 120.0, 0.25, 4);
    ts.push(Channel::point(
        "RAC",
        ChannelKind::Marker,
        "m",
        "mm",
        vec![[0.1, 1.2, 0.3], [f64::NAN; 3], [0.125, 1.25, -0.5], [1e-9, -2.5, 3.0]],
    ));
    ts.push(Channel::scalar("lever_angle", ChannelKind::Angle, "rad", "deg", vec![0.0, 0.5, -0.25, 1.0]));
    ts.events.push(Event { name: "sync".into(), time_s: 0.3 });
    ts.provenance.push("units mm -> m (x 0.001)".into());
    let dir = crate::util::scratch("pyarrow");
    let path = dir.join("m.parquet");
    propel::parquet_io::write_timeseries(&ts, &path).unwrap();
    let script = r#"
import json, math, sys
import pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
md = {k.decode(): v.decode() for k, v in pq.ParquetFile(sys.argv[1]).metadata.metadata.items()}
units = json.loads(md["propel.units"])
out = {
  "columns": t.column_names,
  "time": t.column("time").to_pylist(),
  "RAC.x": [None if (v is None or math.isnan(v)) else v for v in t.column("RAC.x").to_pylist()],
  "lever_angle": t.column("lever_angle").to_pylist(),
  "units": units,
  "rate": md["propel.rate_hz"],
  "frame": md["propel.frame"],
  "events": json.loads(md["propel.events"]),
  "provenance": json.loads(md["propel.provenance"]),
}
print(json.dumps(out))
"#;
    let o = Command::new(python_with_pyarrow()).arg("-c").arg(script).arg(&path).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["columns"], serde_json::json!(["time", "RAC.x", "RAC.y", "RAC.z", "lever_angle"]));
    assert_eq!(v["time"], serde_json::json!([0.25, 0.25 + 1.0 / 120.0, 0.25 + 2.0 / 120.0, 0.25 + 3.0 / 120.0]));
    assert_eq!(v["RAC.x"], serde_json::json!([0.1, null, 0.125, 1e-9]));
    assert_eq!(v["lever_angle"], serde_json::json!([0.0, 0.5, -0.25, 1.0]));
    assert_eq!(v["units"]["RAC.y"], "m");
    assert_eq!(v["units"]["lever_angle"], "rad");
    assert_eq!(v["units"]["time"], "s");
    assert_eq!(v["rate"], "120.0");
    assert_eq!(v["frame"], propel::series::ISB_FRAME);
    assert_eq!(v["events"][0]["name"], "sync");
    assert_eq!(v["provenance"][0], "units mm -> m (x 0.001)");
}

/// Python with pandas and pyarrow.
fn python_with_pandas() -> PathBuf {
    crate::util::python_with(&[("pyarrow", "pyarrow>=15"), ("pandas", "pandas>=2")])
}

/// tests/python/check_parquet.py on `derived`: every `.parquet` file under it read with pandas
/// and pyarrow. Returns the script's report (files, problems).
fn check_parquet(derived: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_parquet.py");
    let o = Command::new(python_with_pandas()).arg(&script).arg(derived).output().unwrap();
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

/// Parquet files per stage folder of one subject of the small sample after `pipeline run`
/// (a propulsion and a static trial; `optimize` holds two scenarios), and of derived/group.
const SUBJECT_PARQUET_FILES: [(&str, usize); 9] = [
    ("ingest", 3),     // propulsion.{markers,forces}, static.markers
    ("preprocess", 2), // propulsion, static
    ("ik", 1),
    ("id", 1),
    ("cycles", 3),    // propulsion.{cycles,curves}, stats
    ("envelopes", 2), // envelopes, summary
    ("optimize", 4),  // {measured,paper}/{best_motion,convergence}
    ("validate", 2),  // validation, curves
    ("tune", 3),      // settings, runs, convergence
];
/// cycle_stats, table1, validation.
const GROUP_PARQUET_FILES: usize = 3;

/// Every Parquet file of a `pipeline run` of the small sample (`project`, subjects `subjects`)
/// reads with pandas and with pyarrow alike, with rows, values, units and metadata intact, and
/// every stage wrote as many files as it should. Called by the test that runs the whole
/// pipeline on the sample (report_stage), so the sample runs once.
pub fn pandas_and_pyarrow_read_every_output(project: &Path, subjects: &[&str]) {
    let derived = project.join("derived");
    let v = check_parquet(&derived);
    let problems: Vec<&str> = v["problems"].as_array().unwrap().iter().map(|p| p.as_str().unwrap()).collect();
    let files = v["files"].as_object().unwrap();
    eprintln!(
        "pandas {} / pyarrow {}: {} Parquet files checked",
        v["pandas"].as_str().unwrap_or("?"),
        v["pyarrow"].as_str().unwrap_or("?"),
        files.len()
    );
    assert!(problems.is_empty(), "{} problems:\n{}", problems.len(), problems.join("\n"));
    // Files per stage: a stage that stops writing (or writes elsewhere) is noticed.
    let mut per_stage: BTreeMap<(String, String), usize> = BTreeMap::new();
    for rel in files.keys() {
        let mut parts = rel.split('/');
        let (who, stage) = (parts.next().unwrap().to_string(), parts.next().unwrap_or("").to_string());
        let stage = if who == "group" { "group".to_string() } else { stage };
        *per_stage.entry((who, stage)).or_default() += 1;
    }
    let mut want: BTreeMap<(String, String), usize> = BTreeMap::new();
    for s in subjects {
        for (stage, n) in SUBJECT_PARQUET_FILES {
            want.insert((s.to_string(), stage.to_string()), n);
        }
    }
    want.insert(("group".into(), "group".into()), GROUP_PARQUET_FILES);
    assert_eq!(per_stage, want, "Parquet files per subject and stage");
    assert_eq!(files.len(), want.values().sum::<usize>());
    for (rel, f) in files {
        assert!(f["rows"].as_u64().unwrap() > 0, "{rel}");
    }
}

#[test]
fn pandas_checker_finds_missing_metadata() {
    // The checker itself: a series and a table written by propel pass; a table without its
    // title (metadata propel.title empty) is reported.
    let dir = crate::util::scratch("pandas-checker");
    let mut ts = TimeSeries::new("lever", 100.0, 0.0, 3);
    ts.push(Channel::scalar("lever_angle", ChannelKind::Angle, "rad", "rad", vec![0.0, f64::NAN, 0.5]));
    std::fs::create_dir_all(dir.join("S01/preprocess")).unwrap();
    propel::parquet_io::write_timeseries(&ts, &dir.join("S01/preprocess/p.parquet")).unwrap();
    let mut t = propel::tables::Table::new("cycles");
    t.add_text("trial", vec!["p1".into(), "p2".into()]).unwrap();
    t.add_float("cycle_time_s", vec![0.9, f64::NAN]).unwrap();
    t.add_int("n", vec![3, 4]).unwrap();
    std::fs::create_dir_all(dir.join("group")).unwrap();
    t.write_parquet(&dir.join("group/t.parquet")).unwrap();
    let v = check_parquet(&dir);
    assert_eq!(v["problems"], serde_json::json!([]), "{v}");
    assert_eq!(v["files"]["S01/preprocess/p.parquet"]["nan"]["lever_angle"], 1, "{v}");
    assert_eq!(v["files"]["group/t.parquet"]["nan"]["cycle_time_s"], 1, "{v}");
    t.title.clear();
    t.write_parquet(&dir.join("group/t.parquet")).unwrap();
    let v = check_parquet(&dir);
    let problems = v["problems"].to_string();
    assert!(problems.contains("group/t.parquet: metadata propel.title missing or empty"), "{problems}");
}
