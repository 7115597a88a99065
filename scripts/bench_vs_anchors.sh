#!/usr/bin/env bash
# Runs the Pinocchio/MuJoCo anchors (../shared/anchors/run.sh) and propel's dynamics
# benchmark in the same session, then prints propel time / anchor time per operation.
# The machine is shared: only ratios from one run of this script are comparable.
#   scripts/bench_vs_anchors.sh                 # full anchors run (minutes; first run builds C++)
#   ANCHOR_SCALE=0.1 ANCHOR_SKIP="opensim biorbd" scripts/bench_vs_anchors.sh   # quick
set -euo pipefail
cd "$(dirname "$0")/.."
ANCHORS=../shared/anchors
OUT=${BENCH_OUT:-target/bench-anchors}
mkdir -p "$OUT"
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
cargo build --release --quiet
BIN="${CARGO_TARGET_DIR:-target}/release/pipeline"
# propel first and last, around the anchors, to see drift
"$BIN" bench dynamics --urdf "$ANCHORS/arms14.urdf" > "$OUT/propel_before.txt"
bash "$ANCHORS/run.sh" > "$OUT/anchors.txt" 2>&1 || echo "anchors run failed (see $OUT/anchors.txt); ratios use what it printed"
"$BIN" bench dynamics --urdf "$ANCHORS/arms14.urdf" > "$OUT/propel_after.txt"
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$OUT" <<'PY'
import sys, pathlib
out = pathlib.Path(sys.argv[1])
res = {}
for f in ["propel_before.txt", "anchors.txt", "propel_after.txt"]:
    p = out / f
    if not p.exists():
        continue
    for line in p.read_text().splitlines():
        if line.startswith("RESULT|"):
            _, lib, model, op, med, mn, unit, how = (line.split("|", 7) + [""] * 8)[:8]
            if unit != "ns":
                continue
            if lib != "propel":
                op = {"aba_local": "aba"}.get(op, op)
            key = (lib, model.replace(".urdf", ""), op)
            res.setdefault(key, []).append(float(med))
ours = {(m, op): min(v) for (lib, m, op), v in res.items() if lib == "propel"}
print("| model | op | propel ns (best of before/after medians) | anchor | anchor ns | propel / anchor |")
print("|---|---|---:|---|---:|---:|")
for (lib, m, op), v in sorted(res.items()):
    if lib == "propel" or (m, op) not in ours:
        continue
    print(f"| {m} | {op} | {ours[(m, op)]:.0f} | {lib} | {v[0]:.0f} | {ours[(m, op)] / v[0]:.2f} |")
PY
