#!/usr/bin/env bash
# Nodes of one run on different hosts. Run this script on each host with the
# role of that host; every argument after HOST:PORT goes to that node:
#
#   distributed.sh router  LISTEN_HOST:PORT                # railcosim router (ROUTED=1 set-ups)
#   distributed.sh master  HOST:PORT  [scenario flags]     # the track-bridge node
#   distributed.sh vehicle HOST:PORT  [scenario flags]     # a vehicle node
#       (CARS=1-5 distributed.sh vehicle ... : this node owns cars 1-5; start one per
#        range, e.g. CARS=6-10 on another host; together they must cover the train once;
#        FMU=FILE.fmu [FMU_MAP=MAP.toml]: the vehicle is that FMU, docs/fmi.md)
#   distributed.sh monitor HOST:PORT  [flags, e.g. --out comfort.json]   # DT=4e-4: the time step
#   distributed.sh logger  HOST:PORT  [flags, e.g. --out run.mcap]
#
# Peer endpoints (default): the master listens on HOST:PORT, the others
# connect to it there. ROUTED=1: every node is a client of the router at
# HOST:PORT (one known endpoint; start the router first).
# TLS=DIR: mutual TLS and access control by role, with the certificates of
# `railcosim certs --out DIR` (give each host ca.pem and its role's .pem and
# .key; keep ca.key off the hosts). Endpoints become tls/HOST:PORT.
#
# Every node must load the same scenario (same file, same flags): the
# handshake compares scenario digests and refuses a mismatch. RUN (the run id)
# must be the same on every host. The master waits for the monitor and the
# logger (WAIT=comfort-monitor to run without a logger) and writes SUMMARY
# (default summary-$RUN.json, relative to the repository). B: where the binaries are.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${B:-target/release}
RUN=${RUN:-shared-run}
role=${1:?role: router|master|vehicle|monitor|logger}
where=${2:?HOST:PORT}
shift 2
proto=tcp
sec=()
if [ -n "${TLS:-}" ]; then proto=tls; sec=(--tls "$TLS"); fi
ep="$proto/$where"
if [ "${ROUTED:-0}" = 1 ]; then
  bus=(--mode client --connect "$ep"); master_bus=("${bus[@]}")
else
  bus=(--connect "$ep"); master_bus=(--listen "$ep")
fi
case "$role" in
  router)
    exec $B/railcosim router --listen "$ep" ${sec[@]+"${sec[@]}"} "$@" ;;
  master)
    exec $B/track-bridge-node --run-id "$RUN" "${master_bus[@]}" ${sec[@]+"${sec[@]}"} \
      --wait-for "${WAIT:-comfort-monitor,mcap-logger}" --summary-json "${SUMMARY:-summary-$RUN.json}" --progress "$@" ;;
  vehicle)
    # Here --cars names the cars this node owns; the train's size is --train-cars.
    v=(); for a in "$@"; do [ "$a" = --cars ] && a=--train-cars; v+=("$a"); done
    fmu=(); [ -n "${FMU:-}" ] && fmu=(--fmu "$FMU"); [ -n "${FMU_MAP:-}" ] && fmu+=(--fmu-map "$FMU_MAP")
    exec $B/vehicle-node --run-id "$RUN" "${bus[@]}" ${sec[@]+"${sec[@]}"} --cars "${CARS:-all}" \
      ${fmu[@]+"${fmu[@]}"} ${v[@]+"${v[@]}"} ;;
  monitor)
    exec $B/comfort-monitor --run-id "$RUN" "${bus[@]}" ${sec[@]+"${sec[@]}"} --dt "${DT:-4e-4}" --verbose "$@" ;;
  logger)
    exec $B/mcap-logger --run-id "$RUN" "${bus[@]}" ${sec[@]+"${sec[@]}"} "$@" ;;
  *) echo "unknown role $role (router, master, vehicle, monitor or logger)" >&2; exit 2 ;;
esac
