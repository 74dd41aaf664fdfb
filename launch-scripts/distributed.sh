#!/usr/bin/env bash
# Nodes of one run on different hosts. Run this script on each host with the
# role of that host:
#
#   distributed.sh master  LISTEN_HOST:PORT         [scenario flags]   # the track-bridge node
#   distributed.sh vehicle MASTER_HOST:PORT         [scenario flags]   # a vehicle node
#       (CARS=1-5 distributed.sh vehicle ... : this node owns cars 1-5; start one per
#        range, e.g. CARS=6-10 on another host; together they must cover the train once)
#   distributed.sh monitor MASTER_HOST:PORT DT_S                       # the comfort monitor
#   distributed.sh logger  MASTER_HOST:PORT                            # the logger
#
# Every node must load the same scenario (same file, same flags): the
# handshake compares scenario digests and refuses a mismatch. RUN (the run id)
# must be the same on every host. The master waits for the monitor and the
# logger (WAIT=comfort-monitor to run without a logger).
#
# Through a Zenoh router instead of peer endpoints: install zenohd
# (`cargo install zenohd`, or the eclipse-zenoh packages of your
# distribution), start `zenohd --listen tcp/0.0.0.0:7447` on one host, and
# point every node at it with --connect tcp/ROUTER:7447 (the master too:
# ROLE=master with CONNECT=1). TLS and authentication come from Zenoh's own
# configuration: pass a JSON5 file with --zenoh-config FILE to every node.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${B:-target/release}
RUN=${RUN:-shared-run}
role=${1:?role: master|vehicle|monitor|logger}
where=${2:?HOST:PORT}
shift 2
case "$role" in
  master)
    if [ "${CONNECT:-0}" = 1 ]; then bus=(--connect "tcp/$where"); else bus=(--listen "tcp/$where"); fi
    exec $B/track-bridge-node --run-id "$RUN" "${bus[@]}" --wait-for "${WAIT:-comfort-monitor,mcap-logger}" --summary-json "summary-$RUN.json" --progress "$@" ;;
  vehicle)
    # Here --cars names the cars this node owns; the train's size is --train-cars.
    v=(); for a in "$@"; do [ "$a" = --cars ] && a=--train-cars; v+=("$a"); done
    exec $B/vehicle-node --run-id "$RUN" --connect "tcp/$where" --cars "${CARS:-all}" ${v[@]+"${v[@]}"} ;;
  monitor) exec $B/comfort-monitor --run-id "$RUN" --connect "tcp/$where" --dt "${1:?DT_S}" --verbose ;;
  logger)  exec $B/mcap-logger --run-id "$RUN" --connect "tcp/$where" ;;
  *) echo "unknown role $role" >&2; exit 2 ;;
esac
