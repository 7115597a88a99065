//! Parquet written by propel reads back in Python with pyarrow with the same values
//! and the units metadata. Python comes from PROPEL_PYTHON (set by .ci/run to a venv
//! with pyarrow), else target/pyenv (created here with pip when missing).

use propel::series::{Channel, ChannelKind, Event, TimeSeries};
use std::path::PathBuf;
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
