//! `pipeline inspect FILE`: what the readers see — format, rates, frames, labels,
//! units (source and converted), gaps per channel, events, analog channels — as text.

use crate::readers::{self, ReadOptions};
use crate::series::{Recording, Samples, TimeSeries};
use std::fmt::Write;
use std::path::Path;

/// A file `pipeline inspect` cannot read.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    #[error(transparent)]
    Read(#[from] crate::readers::ReadError),
    #[error(transparent)]
    Parquet(#[from] crate::parquet_io::ParquetIoError),
}

/// Text description of a recording or of a propel Parquet file.
pub fn inspect_path(path: &Path, opts: &ReadOptions) -> Result<String, InspectError> {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("parquet")) {
        let ts = crate::parquet_io::read_timeseries(path)?;
        let rec = Recording {
            format: "propel Parquet".into(),
            source: path.display().to_string(),
            facts: ts.meta.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
            streams: vec![ts],
        };
        return Ok(describe(&rec));
    }
    let rec = readers::read_path(path, opts)?;
    Ok(describe(&rec))
}

/// Human-readable report of a recording.
pub fn describe(rec: &Recording) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "file:   {}", rec.source);
    let _ = writeln!(s, "format: {}", rec.format);
    for (k, v) in &rec.facts {
        let _ = writeln!(s, "  {k}: {v}");
    }
    for ts in &rec.streams {
        describe_stream(&mut s, ts);
    }
    s
}

fn describe_stream(s: &mut String, ts: &TimeSeries) {
    let _ = writeln!(s, "\nstream {:?}", ts.name);
    let _ = writeln!(
        s,
        "  rate {} Hz, {} samples, start {} s, duration {:.4} s",
        ts.rate_hz,
        ts.len,
        ts.start_s,
        ts.duration_s()
    );
    let _ = writeln!(s, "  frame: {}", ts.frame);
    for p in &ts.provenance {
        let _ = writeln!(s, "  did: {p}");
    }
    let n_points = ts.channels.iter().filter(|c| matches!(c.samples, Samples::Point(_))).count();
    let _ = writeln!(
        s,
        "  channels: {} ({} points, {} scalars)",
        ts.channels.len(),
        n_points,
        ts.channels.len() - n_points
    );
    let _ =
        writeln!(s, "  {:<28} {:<7} {:<10} {:>9} {:>6} {:>8}", "channel", "type", "unit", "missing", "gaps", "longest");
    for c in &ts.channels {
        let gaps = c.gaps();
        let longest = gaps.iter().map(|g| g.1).max().unwrap_or(0);
        let unit = if c.source_unit.is_empty() || c.source_unit == c.unit {
            c.unit.clone()
        } else {
            format!("{} <- {}", c.unit, c.source_unit)
        };
        let ty = match c.samples {
            Samples::Point(_) => "point",
            Samples::Scalar(_) => c.kind.as_str(),
        };
        let _ = writeln!(
            s,
            "  {:<28} {:<7} {:<10} {:>9} {:>6} {:>8}",
            c.name,
            ty,
            unit,
            c.n_missing(),
            gaps.len(),
            longest
        );
    }
    if ts.events.is_empty() {
        let _ = writeln!(s, "  events: none");
    } else {
        let _ = writeln!(s, "  events: {}", ts.events.len());
        for e in &ts.events {
            let _ = writeln!(s, "    {:>10.4} s  {}", e.time_s, e.name);
        }
    }
}
