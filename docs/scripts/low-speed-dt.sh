#!/usr/bin/env bash
# Time-step convergence at low speed (docs/validation.md "Low speeds"): the
# default scenario at 20, 50 and 100 km/h with Δt = 2e-4, 4e-4 (the default)
# and 5.2e-4 s (just inside the contact-frequency limit of validation); writes
# JSON summaries to $OUT and prints a Markdown table.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${OUT:-logs/low-speed-dt}
mkdir -p "$OUT"
BIN=target/release/railcosim
cargo build --release -q
for v in 100 50 20; do
  for dt in 2e-4 4e-4 5.2e-4; do
    [ -s "$OUT/s-$v-$dt.json" ] || "$BIN" run --in-process --quiet --speed-kmh "$v" --dt "$dt" \
      --out "$OUT/run.mcap" --summary-json "$OUT/s-$v-$dt.json" > /dev/null
  done
done
rm -f "$OUT/run.mcap"
python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
print("| speed | Δt (s) | W_z | max acc (m/s²) | ΔW_z vs 2e-4 | Δmax acc vs 2e-4 | bridge defl. (mm) | EN 1990 deck acc (m/s²) | wall (s) |")
print("|---|---|---|---|---|---|---|---|---|")
for v in (20, 50, 100):
    ref = json.load(open(os.path.join(out, f"s-{v}-2e-4.json")))
    for dt in ("2e-4", "4e-4", "5.2e-4"):
        s = json.load(open(os.path.join(out, f"s-{v}-{dt}.json")))
        dw = (s["sperling_wz"] / ref["sperling_wz"] - 1) * 100
        da = (s["max_acc_ms2"] / ref["max_acc_ms2"] - 1) * 100
        print(f"| {v} km/h | {dt} | {s['sperling_wz']:.4f} | {s['max_acc_ms2']:.4f} | {dw:+.3f}% | {da:+.3f}% "
              f"| {s['bridge_midspan_max_deflection_m']*1e3:.3f} | {s['bridge_deck_acc_en1990_ms2']:.3f} | {s['wall_time_s']:.0f} |")
PY
