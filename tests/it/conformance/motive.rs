//! Conformance checks for the OptiTrack Motive CSV reader against `expected.json`
//! (tolerances from the corpus README: CSV values are the same decimal strings, so
//! 1e-9 relative; sums 1e-6 relative; counts, labels and frame numbers exact).

use super::{close, f};
use propel::readers::motive;
use serde_json::Value;

/// The Motive fields [`check`] compares (see `super::unknown_fields`).
pub const FIELDS: &[&str] = &[
    "expected.metadata",
    "expected.header_rows",
    "expected.n_header_lines",
    "expected.n_columns",
    "expected.n_data_rows",
    "expected.n_blank_cells",
    "expected.line_endings",
    "expected.row_field_counts",
    "expected.axis_row",
    "expected.groups_distinct",
    "expected.first_frame",
    "expected.last_frame",
    "expected.first_time",
    "expected.last_time",
    "expected.assets",
    "expected.assets[].type",
    "expected.assets[].name",
    "expected.assets[].first_column",
    "expected.assets[].n_columns",
    "expected.assets[].n_present_rows",
    "expected.assets[].first_present",
    "expected.assets[].first_present.row_index",
    "expected.assets[].first_present.frame",
    "expected.assets[].first_present.time",
    "expected.assets[].first_present.values",
    "expected.samples",
    "expected.samples[].column_index",
    "expected.samples[].row_index",
    "expected.samples[].type",
    "expected.samples[].name",
    "expected.samples[].group",
    "expected.samples[].axis",
    "expected.samples[].frame",
    "expected.samples[].time",
    "expected.samples[].value",
    "expected.column_sums",
];

/// How expected.json names the two unlabelled header rows in `header_rows`.
const GROUP_ROW: &str = "(group row)";
const AXIS_ROW: &str = "Frame/axis row";

/// Same decimal text parsed twice: equal to 1e-9 relative.
fn same_value(a: f64, b: f64) -> bool {
    close(a, b, 1e-12, 1e-9)
}

fn check_count(p: &mut Vec<String>, what: &str, got: usize, want: &Value) {
    if let Some(w) = want.as_u64()
        && got as u64 != w
    {
        p.push(format!("{what}: got {got}, expected {w}"));
    }
}

/// Compares one reader value with an expected JSON number (null = missing, NaN expected).
fn check_value(p: &mut Vec<String>, what: &str, got: f64, want: &Value) {
    if want.is_null() {
        if got.is_finite() {
            p.push(format!("{what}: got {got}, expected missing"));
        }
    } else if !same_value(got, f(want)) {
        p.push(format!("{what}: got {got}, expected {}", f(want)));
    }
}

pub fn check(bytes: &[u8], name: &str, entry: &Value, expect_error: bool) -> Vec<String> {
    let mut p = Vec::new();
    let parsed = motive::parse(bytes, name);
    if expect_error {
        if parsed.is_ok() {
            p.push("expected an error, the reader returned data".into());
        }
        return p;
    }
    let m = match parsed {
        Ok(m) => m,
        Err(e) => return vec![format!("reader error: {e}")],
    };
    let exp = &entry["expected"];
    if exp.is_null() {
        return p;
    }

    // Header key/value pairs.
    if let Some(md) = exp["metadata"].as_object() {
        for (k, v) in md {
            match m.meta(k) {
                None => p.push(format!("metadata {k:?} missing")),
                Some(g) if Some(g) != v.as_str() => p.push(format!("metadata {k:?}: got {g:?}, expected {v}")),
                _ => {}
            }
        }
        if m.metadata.len() != md.len() {
            p.push(format!("metadata: {} keys, expected {}", m.metadata.len(), md.len()));
        }
    }

    check_count(&mut p, "n_columns", m.n_columns, &exp["n_columns"]);
    check_count(&mut p, "n_data_rows", m.n_rows(), &exp["n_data_rows"]);
    check_count(&mut p, "n_blank_cells", m.n_blank_cells, &exp["n_blank_cells"]);
    check_count(&mut p, "n_header_lines", m.n_header_lines, &exp["n_header_lines"]);
    if let Some(le) = exp["line_endings"].as_str()
        && le != m.line_endings
    {
        p.push(format!("line_endings: got {}, expected {le}", m.line_endings));
    }
    if let Some(c) = exp["row_field_counts"].as_array() {
        let want: Vec<usize> = c.iter().filter_map(|v| v.as_u64()).map(|v| v as usize).collect();
        if want != m.row_field_counts {
            p.push(format!("row_field_counts: got {:?}, expected {want:?}", m.row_field_counts));
        }
    }
    if let Some(ax) = exp["axis_row"].as_array() {
        for (i, w) in ax.iter().enumerate() {
            let g = m.axis_row.get(i).map(String::as_str).unwrap_or("");
            if Some(g) != w.as_str() {
                p.push(format!("axis_row[{i}]: got {g:?}, expected {w}"));
            }
        }
    }
    // Header rows: the labelled rows (Type, Name, ID, ...) the reader names, then
    // the group row and the axis row, which expected.json writes as placeholders.
    // expected.json lists the labelled rows sorted (ID, Name, Type; the file has
    // Type, Name, ID), so they are compared as a set.
    match exp["header_rows"].as_array() {
        Some(rows) => {
            let mut want: Vec<&str> = rows.iter().map(|v| v.as_str().unwrap_or("?")).collect();
            let mut got: Vec<&str> = m.header_rows.iter().map(String::as_str).collect();
            let labelled = want.len().saturating_sub(2);
            want[..labelled].sort_unstable();
            got.sort_unstable();
            got.extend([GROUP_ROW, AXIS_ROW]);
            if got != want {
                p.push(format!("header_rows: got {got:?}, expected {want:?}"));
            }
        }
        None => p.push(format!("header_rows: expected a list, got {}", exp["header_rows"])),
    }
    if let Some(gs) = exp["groups_distinct"].as_array() {
        let mut got: Vec<&str> = Vec::new();
        for c in m.assets.iter().flat_map(|a| a.columns.iter()) {
            if !got.contains(&c.group.as_str()) {
                got.push(&c.group);
            }
        }
        let want: Vec<&str> = gs.iter().filter_map(Value::as_str).collect();
        if got != want {
            p.push(format!("groups_distinct: got {got:?}, expected {want:?}"));
        }
    }

    // First/last frame and time.
    for (key, got) in [("first_frame", m.frames.first()), ("last_frame", m.frames.last())] {
        if let Some(w) = exp[key].as_i64()
            && got != Some(&w)
        {
            p.push(format!("{key}: got {got:?}, expected {w}"));
        }
    }
    for (key, got) in [("first_time", m.times.first()), ("last_time", m.times.last())] {
        if !exp[key].is_null() {
            check_value(&mut p, key, got.copied().unwrap_or(f64::NAN), &exp[key]);
        }
    }

    // Assets.
    if let Some(assets) = exp["assets"].as_array() {
        if assets.len() != m.assets.len() {
            p.push(format!("assets: got {}, expected {}", m.assets.len(), assets.len()));
        }
        for (i, (w, a)) in assets.iter().zip(&m.assets).enumerate() {
            let what = format!("asset {i} ({})", a.name);
            if w["type"].as_str() != Some(a.type_name.as_str()) {
                p.push(format!("{what}: type {:?}, expected {}", a.type_name, w["type"]));
            }
            if w["name"].as_str() != Some(a.name.as_str()) {
                p.push(format!("{what}: name {:?}, expected {}", a.name, w["name"]));
            }
            check_count(&mut p, &format!("{what} first_column"), a.first_column, &w["first_column"]);
            check_count(&mut p, &format!("{what} n_columns"), a.columns.len(), &w["n_columns"]);
            check_count(&mut p, &format!("{what} n_present_rows"), a.n_present_rows(), &w["n_present_rows"]);
            let fp = &w["first_present"];
            if fp.is_null() {
                if let Some(r) = a.first_present() {
                    p.push(format!("{what}: first present row {r}, expected none"));
                }
                continue;
            }
            let Some(r) = a.first_present() else {
                p.push(format!("{what}: no present row, expected row {}", fp["row_index"]));
                continue;
            };
            check_count(&mut p, &format!("{what} first_present.row_index"), r, &fp["row_index"]);
            if let Some(fr) = fp["frame"].as_i64()
                && m.frames.get(r) != Some(&fr)
            {
                p.push(format!("{what}: first present frame {:?}, expected {fr}", m.frames.get(r)));
            }
            if !fp["time"].is_null() {
                check_value(
                    &mut p,
                    &format!("{what} first_present.time"),
                    m.times.get(r).copied().unwrap_or(f64::NAN),
                    &fp["time"],
                );
            }
            for (k, v) in fp["values"].as_array().into_iter().flatten().enumerate() {
                let got = a.columns.get(k).and_then(|c| c.values.get(r)).copied().unwrap_or(f64::NAN);
                check_value(&mut p, &format!("{what} first_present.values[{k}]"), got, v);
            }
        }
    }

    // Individual samples.
    for s in exp["samples"].as_array().into_iter().flatten() {
        let (Some(ci), Some(ri)) = (s["column_index"].as_u64(), s["row_index"].as_u64()) else {
            p.push(format!("sample without column_index/row_index: {s}"));
            continue;
        };
        let (ci, ri) = (ci as usize, ri as usize);
        let what = format!("sample column {ci} row {ri}");
        let Some((a, c)) = m.column(ci) else {
            p.push(format!("{what}: no such column"));
            continue;
        };
        if let Some(n) = s["name"].as_str()
            && n != a.name
        {
            p.push(format!("{what}: asset {:?}, expected {n:?}", a.name));
        }
        if let Some(t) = s["type"].as_str()
            && t != a.type_name
        {
            p.push(format!("{what}: asset type {:?}, expected {t:?}", a.type_name));
        }
        if !s["time"].is_null() {
            check_value(&mut p, &format!("{what} time"), m.times.get(ri).copied().unwrap_or(f64::NAN), &s["time"]);
        }
        if let Some(g) = s["group"].as_str()
            && g != c.group
        {
            p.push(format!("{what}: group {:?}, expected {g:?}", c.group));
        }
        if let Some(x) = s["axis"].as_str()
            && x != c.axis
        {
            p.push(format!("{what}: axis {:?}, expected {x:?}", c.axis));
        }
        if let Some(fr) = s["frame"].as_i64()
            && m.frames.get(ri) != Some(&fr)
        {
            p.push(format!("{what}: frame {:?}, expected {fr}", m.frames.get(ri)));
        }
        match c.values.get(ri) {
            None => p.push(format!("{what}: row out of range ({} rows)", c.values.len())),
            Some(&v) => check_value(&mut p, &what, v, &s["value"]),
        }
    }

    // Column sums (data columns from file column 2 on, present cells only).
    if let Some(sums) = exp["column_sums"].as_array() {
        for (k, w) in sums.iter().enumerate() {
            let got: f64 = m.column(k + 2).map_or(f64::NAN, |(_, c)| c.values.iter().filter(|v| v.is_finite()).sum());
            if !close(got, f(w), 1e-12, 1e-6) {
                p.push(format!("column_sums[{k}] (column {}): got {got}, expected {}", k + 2, f(w)));
            }
        }
        if m.n_columns != sums.len() + 2 {
            p.push(format!(
                "column_sums: {} expected, file has {} data columns",
                sums.len(),
                m.n_columns.saturating_sub(2)
            ));
        }
    }

    // The conversion must also succeed on the same bytes.
    match motive::read(bytes, name, None) {
        Err(e) => p.push(format!("read: {e}")),
        Ok(r) => match r.stream("markers") {
            None => p.push("read: no \"markers\" stream".into()),
            Some(s) if s.len != m.n_rows() => p.push(format!("read: {} samples, expected {}", s.len, m.n_rows())),
            Some(_) => {}
        },
    }
    p
}
