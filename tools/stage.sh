#!/usr/bin/env bash
# stage.sh NAME CMD...: run CMD as one stage of `make test`, then append "NAME SECONDS EXIT" to
# $STAGE_LOG (the Makefile prints the stages' table at the end: tools/stage.sh --report).
set -u
log=${STAGE_LOG:-.stage_times}
if [ "${1:-}" = "--report" ]; then
  [ -f "$log" ] || exit 0
  awk 'BEGIN { printf "\nstage times (wall):\n" }
       { t += $2; printf "  %-10s %5d s%s\n", $1, $2, ($3 == 0 ? "" : "  (exit " $3 ")") }
       END { printf "  %-10s %5d s (%.1f min)\n", "total", t, t / 60 }' "$log"
  exit 0
fi
name=$1
shift
start=$(date +%s)
"$@"
rc=$?
echo "$name $(( $(date +%s) - start )) $rc" >> "$log"
exit $rc
