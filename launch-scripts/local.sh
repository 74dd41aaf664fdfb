#!/usr/bin/env bash
# The four nodes of one run started by hand on this machine, one line each:
# what `railcosim run` does for you. Any extra arguments are scenario flags
# given to every node (they must all load the same scenario), e.g.
#   launch-scripts/local.sh --speed-kmh 200 --track-class 4
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
B=target/release
RUN=${RUN:-local-$$}
PORT=${PORT:-7447}
EP=tcp/127.0.0.1:$PORT
# The monitor needs the time step: the default scenario's (pass DT=... if you change it).
DT=${DT:-4e-4}
# For the vehicle node `--cars` names the cars it owns; the train's size is --train-cars.
VARGS=(); for a in "$@"; do [ "$a" = --cars ] && a=--train-cars; VARGS+=("$a"); done
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT

# The track-bridge node listens and runs the coupling master; it waits for the others.
$B/track-bridge-node --run-id "$RUN" --listen "$EP" --wait-for comfort-monitor,mcap-logger --summary-json "summary-$RUN.json" --progress "$@" &
MASTER=$!
$B/vehicle-node      --run-id "$RUN" --connect "$EP" ${VARGS[@]+"${VARGS[@]}"} &
$B/comfort-monitor   --run-id "$RUN" --connect "$EP" --dt "$DT" --out "comfort-$RUN.json" &
$B/mcap-logger       --run-id "$RUN" --connect "$EP" --out "logs/$RUN.mcap" &

wait $MASTER
wait
echo "summary: summary-$RUN.json, comfort monitor: comfort-$RUN.json, log: logs/$RUN.mcap (railcosim inspect logs/$RUN.mcap)"
