"""Loads .mot/.sto files with OpenSim's Python API (pip package `opensim`) and prints, per file,
the column labels, the times, the inDegrees header value and the data (NaN as null) as JSON.

usage: check_opensim.py FILE...
"""
import json
import math
import sys

import opensim


def main():
    out = {}
    for path in sys.argv[1:]:
        table = opensim.TimeSeriesTable(path)
        labels = list(table.getColumnLabels())
        times = list(table.getIndependentColumn())
        rows = []
        for i in range(table.getNumRows()):
            row = table.getRowAtIndex(i)
            rows.append([None if math.isnan(row[j]) else row[j] for j in range(row.size())])
        keys = list(table.getTableMetaDataKeys())
        in_degrees = table.getTableMetaDataAsString("inDegrees") if "inDegrees" in keys else None
        # The Storage reader (OpenSim's older API, used by its tools) must load it too.
        storage = opensim.Storage(path)
        out[path] = {
            "labels": labels,
            "times": times,
            "rows": rows,
            "in_degrees": in_degrees,
            "storage_rows": storage.getSize(),
            "storage_in_degrees": storage.isInDegrees(),
        }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
