//! Stores a [`TimeSeries`] as Parquet through polars, with everything that is not a
//! number in the file's key-value metadata, so polars, pyarrow and pandas users can
//! read derived files directly.
//!
//! Layout: column `time` (s), then one Float64 column per scalar channel (its name)
//! and three per point channel (`<name>.x`, `<name>.y`, `<name>.z`). Missing samples
//! are NaN. Metadata keys (all values are strings, JSON where structured):
//!
//! | key | value |
//! |---|---|
//! | `propel.format` | `"propel-timeseries/1"` |
//! | `propel.stream` | stream name ("markers", "lever", ...) |
//! | `propel.rate_hz`, `propel.start_s` | time base |
//! | `propel.frame` | frame of point/vector channels |
//! | `propel.units` | JSON object: column -> SI unit (`time` -> `s`) |
//! | `propel.channels` | JSON array of {name, type: point\|scalar, kind, unit, source_unit} |
//! | `propel.events` | JSON array of {name, time_s} |
//! | `propel.provenance` | JSON array of strings, in order |
//! | `propel.meta` | JSON object of free-form facts |

use crate::series::{Channel, ChannelKind, Event, Samples, TimeSeries};
use polars::prelude::*;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::Path;

pub const FORMAT_TAG: &str = "propel-timeseries/1";

/// Errors from Parquet I/O, with the path.
#[derive(Debug, thiserror::Error)]
pub enum ParquetIoError {
    #[error("{path}: {source}")]
    Polars { path: String, source: PolarsError },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a propel time series: {what}")]
    Format { path: String, what: String },
}

fn col_names(ch: &Channel) -> Vec<String> {
    match ch.samples {
        Samples::Point(_) => ["x", "y", "z"].iter().map(|a| format!("{}.{a}", ch.name)).collect(),
        Samples::Scalar(_) => vec![ch.name.clone()],
    }
}

/// The key-value metadata written with `ts`.
pub fn metadata_of(ts: &TimeSeries) -> Vec<(String, String)> {
    let mut units = serde_json::Map::new();
    units.insert("time".into(), json!("s"));
    let mut chans = Vec::new();
    for ch in &ts.channels {
        for c in col_names(ch) {
            units.insert(c, json!(ch.unit));
        }
        chans.push(json!({
            "name": ch.name,
            "type": match ch.samples { Samples::Point(_) => "point", Samples::Scalar(_) => "scalar" },
            "kind": ch.kind.as_str(),
            "unit": ch.unit,
            "source_unit": ch.source_unit,
        }));
    }
    let events: Vec<Value> = ts.events.iter().map(|e| json!({"name": e.name, "time_s": e.time_s})).collect();
    vec![
        ("propel.format".into(), FORMAT_TAG.into()),
        ("propel.stream".into(), ts.name.clone()),
        ("propel.rate_hz".into(), format!("{:?}", ts.rate_hz)),
        ("propel.start_s".into(), format!("{:?}", ts.start_s)),
        ("propel.frame".into(), ts.frame.clone()),
        ("propel.units".into(), Value::Object(units).to_string()),
        ("propel.channels".into(), Value::Array(chans).to_string()),
        ("propel.events".into(), Value::Array(events).to_string()),
        ("propel.provenance".into(), json!(ts.provenance).to_string()),
        ("propel.meta".into(), json!(ts.meta).to_string()),
    ]
}

/// The polars frame of `ts` (no metadata).
pub fn to_dataframe(ts: &TimeSeries) -> PolarsResult<DataFrame> {
    let mut cols: Vec<Column> = Vec::with_capacity(1 + 3 * ts.channels.len());
    cols.push(Column::new("time".into(), ts.times()));
    for ch in &ts.channels {
        match &ch.samples {
            Samples::Scalar(v) => cols.push(Column::new(ch.name.as_str().into(), v.as_slice())),
            Samples::Point(p) => {
                for (k, name) in col_names(ch).into_iter().enumerate() {
                    let v: Vec<f64> = p.iter().map(|q| q[k]).collect();
                    cols.push(Column::new(name.into(), v));
                }
            }
        }
    }
    DataFrame::new(ts.len, cols)
}

/// Writes `ts` to `path` (zstd-compressed Parquet). Not atomic by itself: stages
/// write through [`crate::atomic`].
pub fn write_timeseries(ts: &TimeSeries, path: &Path) -> Result<(), ParquetIoError> {
    let p = path.display().to_string();
    let mut df = to_dataframe(ts).map_err(|source| ParquetIoError::Polars { path: p.clone(), source })?;
    let file = std::fs::File::create(path).map_err(|source| ParquetIoError::Io { path: p.clone(), source })?;
    ParquetWriter::new(file)
        .with_compression(ParquetCompression::Zstd(None))
        .with_key_value_metadata(Some(KeyValueMetadata::from_static(metadata_of(ts))))
        .finish(&mut df)
        .map_err(|source| ParquetIoError::Polars { path: p, source })?;
    Ok(())
}

/// A Parquet file's key-value metadata (key -> value).
pub type KeyValues = BTreeMap<String, String>;

/// Reads the key-value metadata of a Parquet file.
pub fn read_metadata(path: &Path) -> Result<KeyValues, ParquetIoError> {
    let p = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| ParquetIoError::Io { path: p.clone(), source })?;
    let mut reader = ParquetReader::new(file);
    let md = reader.get_metadata().map_err(|source| ParquetIoError::Polars { path: p, source })?;
    Ok(md
        .key_value_metadata()
        .iter()
        .flatten()
        .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
        .collect())
}

/// Number of rows of a Parquet file.
pub fn row_count(path: &Path) -> Result<usize, ParquetIoError> {
    let p = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| ParquetIoError::Io { path: p.clone(), source })?;
    ParquetReader::new(file).num_rows().map_err(|source| ParquetIoError::Polars { path: p, source })
}

/// Reads everything but the samples: the returned series has `len` = the file's row
/// count and channels with empty sample vectors.
pub fn read_header(path: &Path) -> Result<TimeSeries, ParquetIoError> {
    let p = path.display().to_string();
    let bad = |what: &str| ParquetIoError::Format { path: p.clone(), what: what.to_string() };
    let kv = read_metadata(path)?;
    if kv.get("propel.format").map(String::as_str) != Some(FORMAT_TAG) {
        return Err(bad("missing propel.format metadata"));
    }
    let get = |k: &str| kv.get(k).ok_or_else(|| bad(&format!("missing {k}")));
    let num = |k: &str| -> Result<f64, ParquetIoError> { get(k)?.parse::<f64>().map_err(|_| bad(k)) };
    let json_of = |k: &str| -> Result<Value, ParquetIoError> { serde_json::from_str(get(k)?).map_err(|_| bad(k)) };
    let rows = row_count(path)?;
    let mut ts = TimeSeries::new(get("propel.stream")?.clone(), num("propel.rate_hz")?, num("propel.start_s")?, rows);
    ts.frame = get("propel.frame")?.clone();
    for c in json_of("propel.channels")?.as_array().ok_or_else(|| bad("propel.channels"))? {
        let name = c["name"].as_str().ok_or_else(|| bad("channel name"))?.to_string();
        let kind = ChannelKind::parse(c["kind"].as_str().unwrap_or("other")).unwrap_or(ChannelKind::Other);
        let unit = c["unit"].as_str().unwrap_or_default().to_string();
        let source_unit = c["source_unit"].as_str().unwrap_or_default().to_string();
        let samples = if c["type"] == "point" { Samples::Point(Vec::new()) } else { Samples::Scalar(Vec::new()) };
        ts.channels.push(Channel { name, kind, unit, source_unit, samples });
    }
    for e in json_of("propel.events")?.as_array().ok_or_else(|| bad("propel.events"))? {
        ts.events.push(Event {
            name: e["name"].as_str().unwrap_or_default().to_string(),
            time_s: e["time_s"].as_f64().unwrap_or(f64::NAN),
        });
    }
    ts.provenance = serde_json::from_value(json_of("propel.provenance")?).map_err(|_| bad("propel.provenance"))?;
    ts.meta = serde_json::from_value(json_of("propel.meta")?).map_err(|_| bad("propel.meta"))?;
    Ok(ts)
}

/// Reads rows `start .. start + len` (clamped to the file) of a propel series. The
/// returned series' `start_s` is the time of its first row.
pub fn read_rows(path: &Path, start: usize, len: usize) -> Result<TimeSeries, ParquetIoError> {
    read_rows_of(path, start, len, None)
}

/// [`read_rows`] of only the named channels (all when `channels` is None; names the file does
/// not have are skipped: check the result), so a stage reads no more columns than it uses.
pub fn read_rows_of(
    path: &Path,
    start: usize,
    len: usize,
    channels: Option<&[&str]>,
) -> Result<TimeSeries, ParquetIoError> {
    let mut ts = read_header(path)?;
    if let Some(names) = channels {
        ts.channels.retain(|c| names.contains(&c.name.as_str()));
    }
    let mut cols = vec!["time".to_string()];
    for ch in &ts.channels {
        match ch.samples {
            Samples::Point(_) => cols.extend(["x", "y", "z"].iter().map(|a| format!("{}.{a}", ch.name))),
            Samples::Scalar(_) => cols.push(ch.name.clone()),
        }
    }
    let p = path.display().to_string();
    let bad = |what: &str| ParquetIoError::Format { path: p.clone(), what: what.to_string() };
    let start = start.min(ts.len);
    let len = len.min(ts.len - start);
    let file = std::fs::File::open(path).map_err(|source| ParquetIoError::Io { path: p.clone(), source })?;
    let df = ParquetReader::new(file)
        .with_columns(Some(cols))
        .with_slice(Some((start, len)))
        .finish()
        .map_err(|source| ParquetIoError::Polars { path: p.clone(), source })?;
    let column = |name: &str| -> Result<Vec<f64>, ParquetIoError> {
        let c = df.column(name).map_err(|_| bad(&format!("missing column {name}")))?;
        let f = c.f64().map_err(|_| bad(&format!("column {name} is not Float64")))?;
        Ok(f.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
    };
    if df.height() != len {
        return Err(bad("row slice shorter than the file's row count"));
    }
    ts.start_s += start as f64 / ts.rate_hz;
    ts.len = len;
    for ch in &mut ts.channels {
        ch.samples = match ch.samples {
            Samples::Point(_) => {
                let xyz: Vec<Vec<f64>> =
                    ["x", "y", "z"].iter().map(|a| column(&format!("{}.{a}", ch.name))).collect::<Result<_, _>>()?;
                Samples::Point((0..len).map(|i| [xyz[0][i], xyz[1][i], xyz[2][i]]).collect())
            }
            Samples::Scalar(_) => Samples::Scalar(column(&ch.name)?),
        };
    }
    Ok(ts)
}

/// Every row of only the named channels (those the file has), so a long trial's other columns
/// are never loaded.
pub fn read_channels(path: &Path, channels: &[&str]) -> Result<TimeSeries, ParquetIoError> {
    read_rows_of(path, 0, usize::MAX, Some(channels))
}

/// Reads a whole file written by [`write_timeseries`] or [`SeriesWriter`].
pub fn read_timeseries(path: &Path) -> Result<TimeSeries, ParquetIoError> {
    read_rows(path, 0, usize::MAX)
}

/// Streams a series to Parquet chunk by chunk (one row group per chunk), so a long
/// trial never needs to be in memory whole. The metadata comes from `header` (its
/// channels define the columns; its samples are ignored); the time column is
/// `header.start_s + row / header.rate_hz` over all rows written.
pub struct SeriesWriter {
    path: String,
    header: TimeSeries,
    writer: polars::io::parquet::write::BatchedWriter<std::fs::File>,
    rows: usize,
}

impl SeriesWriter {
    pub fn create(path: &Path, header: &TimeSeries) -> Result<SeriesWriter, ParquetIoError> {
        let p = path.display().to_string();
        let mut empty = header.clone();
        empty.len = 0;
        for ch in &mut empty.channels {
            ch.samples = match ch.samples {
                Samples::Point(_) => Samples::Point(Vec::new()),
                Samples::Scalar(_) => Samples::Scalar(Vec::new()),
            };
        }
        let df = to_dataframe(&empty).map_err(|source| ParquetIoError::Polars { path: p.clone(), source })?;
        let file = std::fs::File::create(path).map_err(|source| ParquetIoError::Io { path: p.clone(), source })?;
        let writer = ParquetWriter::new(file)
            .with_compression(ParquetCompression::Zstd(None))
            .with_key_value_metadata(Some(KeyValueMetadata::from_static(metadata_of(header))))
            .batched(df.schema())
            .map_err(|source| ParquetIoError::Polars { path: p.clone(), source })?;
        Ok(SeriesWriter { path: p, header: empty, writer, rows: 0 })
    }

    /// Appends a chunk with the header's channels (same names and types, in order).
    pub fn write_chunk(&mut self, chunk: &TimeSeries) -> Result<(), ParquetIoError> {
        let bad = |what: String| ParquetIoError::Format { path: self.path.clone(), what };
        if chunk.channels.len() != self.header.channels.len()
            || chunk.channels.iter().zip(&self.header.channels).any(|(a, b)| a.name != b.name)
        {
            return Err(bad("chunk channels differ from the header's".into()));
        }
        let mut c = chunk.clone();
        c.start_s = self.header.start_s;
        c.rate_hz = self.header.rate_hz;
        let mut df = to_dataframe(&c).map_err(|source| ParquetIoError::Polars { path: self.path.clone(), source })?;
        let t: Vec<f64> =
            (0..chunk.len).map(|i| self.header.start_s + (self.rows + i) as f64 / self.header.rate_hz).collect();
        df.replace("time", Column::new("time".into(), t))
            .map_err(|source| ParquetIoError::Polars { path: self.path.clone(), source })?;
        self.writer.write_batch(&df).map_err(|source| ParquetIoError::Polars { path: self.path.clone(), source })?;
        self.rows += chunk.len;
        Ok(())
    }

    pub fn finish(self) -> Result<usize, ParquetIoError> {
        self.writer.finish().map_err(|source| ParquetIoError::Polars { path: self.path.clone(), source })?;
        Ok(self.rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_values_nan_and_metadata() {
        let mut ts = TimeSeries::new("markers", 120.0, 0.5, 3);
        ts.push(Channel::point(
            "R.ASIS",
            ChannelKind::Marker,
            "m",
            "mm",
            vec![[1.0, 2.0, 3.0], [f64::NAN; 3], [4.0, 5.0, 6.5]],
        ));
        ts.push(Channel::scalar("angle", ChannelKind::Angle, "rad", "deg", vec![0.1, 0.2, f64::NAN]));
        ts.events.push(Event { name: "sync".into(), time_s: 0.51 });
        ts.provenance.push("test".into());
        ts.meta.insert("k".into(), "v".into());
        let dir = std::env::temp_dir().join(format!("propel-pq-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.parquet");
        write_timeseries(&ts, &path).unwrap();
        let back = read_timeseries(&path).unwrap();
        assert_eq!(back.len, 3);
        assert_eq!(back.rate_hz, 120.0);
        assert_eq!(back.start_s, 0.5);
        assert_eq!(back.events, ts.events);
        assert_eq!(back.provenance, ts.provenance);
        let Samples::Point(p) = &back.channels[0].samples else { panic!() };
        assert_eq!(p[0], [1.0, 2.0, 3.0]);
        assert!(p[1][0].is_nan());
        assert_eq!(back.channels[1].unit, "rad");
        let kv = read_metadata(&path).unwrap();
        let units: Value = serde_json::from_str(&kv["propel.units"]).unwrap();
        assert_eq!(units["R.ASIS.x"], "m");
        std::fs::remove_dir_all(&dir).ok();
    }
}
