"""Reads every .parquet file under a derived/ folder with both pandas and pyarrow and checks
that they agree and that propel's key-value metadata is intact (tests/it/pyarrow_readback.rs).

Usage: check_parquet.py DERIVED_DIR

Per file: rows > 0 and equal between pandas and pyarrow; the same columns; every numeric column
equal in both (NaN/null count, first and last values, all values); `time` of a time series
finite and increasing; the metadata of src/parquet_io.rs (propel-timeseries/1: stream, rate,
start, frame, units for every column, channels covering every column) or of src/tables.rs
(propel-table/1: title, extra pairs) present and non-empty. Prints one JSON object: per file
(path relative to DERIVED_DIR) its format, rows, columns and NaN counts, and the list of
problems found; exits 0 either way (the test asserts on the problems).
"""

import json
import math
import pathlib
import sys

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

TIMESERIES = "propel-timeseries/1"
TABLE = "propel-table/1"


def is_text(t):
    """Utf8 in any of Arrow's layouts (polars writes string_view)."""
    view = getattr(pa.types, "is_string_view", lambda _: False)
    return pa.types.is_string(t) or pa.types.is_large_string(t) or view(t)


def check_file(path, rel, problems):
    def bad(msg):
        problems.append(f"{rel}: {msg}")

    t = pq.read_table(path)
    df = pd.read_parquet(path)
    md = {k.decode(): v.decode() for k, v in (pq.ParquetFile(path).metadata.metadata or {}).items()}
    info = {"rows": t.num_rows, "columns": len(t.column_names), "nan": {}}
    if t.num_rows == 0:
        bad("no rows")
    if len(df) != t.num_rows:
        bad(f"pandas reads {len(df)} rows, pyarrow {t.num_rows}")
    if list(df.columns) != t.column_names:
        bad(f"pandas columns {list(df.columns)} != pyarrow {t.column_names}")

    # Values: every numeric column the same in pandas and pyarrow.
    for name in t.column_names:
        col = t.column(name)
        if name not in df.columns:
            continue
        if pa.types.is_floating(col.type) or pa.types.is_integer(col.type):
            a = np.array([math.nan if v is None else float(v) for v in col.to_pylist()], dtype=float)
            p = df[name].to_numpy(dtype=float, na_value=math.nan)
            na, np_ = int(np.isnan(a).sum()), int(np.isnan(p).sum())
            info["nan"][name] = na
            if na != np_:
                bad(f"{name}: {na} NaN/null in pyarrow, {np_} in pandas")
            finite = a[~np.isnan(a)]
            finite_p = p[~np.isnan(p)]
            if len(finite) and len(finite_p) and (finite[0] != finite_p[0] or finite[-1] != finite_p[-1]):
                bad(f"{name}: first/last {finite[0]}/{finite[-1]} in pyarrow, {finite_p[0]}/{finite_p[-1]} in pandas")
            if not np.array_equal(a, p, equal_nan=True):
                bad(f"{name}: values differ between pandas and pyarrow")
            if pa.types.is_integer(col.type) and col.null_count:
                bad(f"{name}: integer column with {col.null_count} nulls")
        elif is_text(col.type):
            if col.to_pylist() != df[name].tolist():
                bad(f"{name}: text differs between pandas and pyarrow")
        else:
            bad(f"{name}: unexpected column type {col.type}")

    fmt = md.get("propel.format")
    info["format"] = fmt
    if fmt == TIMESERIES:
        for key in ["propel.stream", "propel.rate_hz", "propel.start_s", "propel.frame", "propel.units",
                    "propel.channels", "propel.events", "propel.provenance", "propel.meta"]:
            if not md.get(key):
                bad(f"metadata {key} missing or empty")
        try:
            units = json.loads(md.get("propel.units", "{}"))
            channels = json.loads(md.get("propel.channels", "[]"))
            for key in ["propel.events", "propel.provenance", "propel.meta"]:
                json.loads(md.get(key, "null"))
            rate = float(md.get("propel.rate_hz", "nan"))
            float(md.get("propel.start_s", "nan"))
        except ValueError as e:
            bad(f"metadata does not parse: {e}")
            return info
        if not rate > 0:
            bad(f"propel.rate_hz {rate}")
        for name in t.column_names:
            if not units.get(name):
                bad(f"no unit for column {name}")
        if t.column_names[:1] != ["time"] or units.get("time") != "s":
            bad("the first column is not time in s")
        covered = {"time"}
        for c in channels:
            if not c.get("name") or not c.get("unit") or not c.get("kind"):
                bad(f"channel entry {c} lacks a name, unit or kind")
            names = [f"{c.get('name')}.{a}" for a in "xyz"] if c.get("type") == "point" else [c.get("name")]
            covered.update(names)
            for n in names:
                if units.get(n) != c.get("unit"):
                    bad(f"{n}: unit {units.get(n)!r} in propel.units, {c.get('unit')!r} in propel.channels")
        if covered != set(t.column_names):
            bad(f"propel.channels covers {sorted(covered ^ set(t.column_names))} wrongly")
        # The schema: time is finite and increasing.
        if "time" in t.column_names:
            time = np.array(t.column("time").to_pylist(), dtype=float)
            if not np.all(np.isfinite(time)):
                bad("time has non-finite values")
            elif len(time) > 1 and not np.all(np.diff(time) > 0):
                bad("time is not increasing")
    elif fmt == TABLE:
        if not md.get("propel.title"):
            bad("metadata propel.title missing or empty")
        for k, v in md.items():
            if k.startswith("propel.") and not v:
                bad(f"metadata {k} is empty")
    else:
        bad(f"propel.format is {fmt!r}")
    return info


def main():
    root = pathlib.Path(sys.argv[1])
    problems = []
    files = {}
    for path in sorted(root.rglob("*.parquet")):
        rel = path.relative_to(root).as_posix()
        try:
            files[rel] = check_file(path, rel, problems)
        except Exception as e:  # a file pandas or pyarrow cannot read is a finding, not a crash
            problems.append(f"{rel}: cannot read: {type(e).__name__}: {e}")
    print(json.dumps({"pandas": pd.__version__, "pyarrow": pa.__version__, "files": files, "problems": problems}))


if __name__ == "__main__":
    main()
