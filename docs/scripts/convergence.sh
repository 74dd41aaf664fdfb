#!/usr/bin/env bash
# Time-step and mode-count convergence of the default scenario (docs/validation.md):
# W_z and maximum acceleration at 100 and 400 km/h, base vs dt/2 vs 2x bridge modes
# vs 2x rail elements per bay. Writes JSON summaries to $OUT and prints a Markdown table.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${OUT:-logs/convergence}
mkdir -p "$OUT"
BIN=target/release/railcosim
cargo build --release -q
run() { # name speed extra...
  local name=$1 v=$2; shift 2
  [ -s "$OUT/$name-$v.json" ] || "$BIN" run --quiet --speed-kmh "$v" "$@" --summary-json "$OUT/$name-$v.json" > /dev/null
}
for v in 400 100; do
  run base "$v" &
  run dt-half "$v" --dt 2e-4 &
  wait
  run modes-x2 "$v" --set bridge.modes=12 &
  run elements-x2 "$v" --set track.elements_per_bay=4 &
  wait
done
python3 - "$OUT" <<'PY'
import json, sys, os
out = sys.argv[1]
print("| speed | case | W_z | max acc (m/s²) | ΔW_z vs base | Δmax acc vs base | bridge max defl. (mm) | wall (s) |")
print("|---|---|---|---|---|---|---|---|")
for v in (100, 400):
    base = json.load(open(os.path.join(out, f"base-{v}.json")))
    for name in ("base", "dt-half", "modes-x2", "elements-x2"):
        s = json.load(open(os.path.join(out, f"{name}-{v}.json")))
        dw = (s["sperling_wz"] / base["sperling_wz"] - 1) * 100
        da = (s["max_acc_ms2"] / base["max_acc_ms2"] - 1) * 100
        print(f"| {v} km/h | {name} | {s['sperling_wz']:.4f} | {s['max_acc_ms2']:.4f} | {dw:+.2f}% | {da:+.2f}% | {s['bridge_midspan_max_deflection_m']*1e3:.3f} | {s['wall_time_s']:.0f} |")
PY
