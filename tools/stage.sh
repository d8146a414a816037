#!/usr/bin/env bash
# stage.sh NAME CMD...: run CMD as one stage of `make test`, then append "NAME SECONDS EXIT" to
# $STAGE_LOG (the Makefile prints the stages' table at the end: tools/stage.sh --report).
set -u
log=${STAGE_LOG:-.stage_times}
if [ "${1:-}" = "--report" ]; then
  [ -f "$log" ] || exit 0
  # one row per stage (its commands summed), in the order the stages first ran
  awk '!($1 in s) { order[++n] = $1 } { s[$1] += $2; t += $2; if ($3 != 0) rc[$1] = $3 }
       END { printf "\nstage times (wall):\n"
             for (i = 1; i <= n; i++) { k = order[i]
               printf "  %-10s %5d s%s\n", k, s[k], (k in rc ? "  (exit " rc[k] ")" : "") }
             printf "  %-10s %5d s (%.1f min)\n", "total", t, t / 60 }' "$log"
  exit 0
fi
name=$1
shift
start=$(date +%s)
"$@"
rc=$?
echo "$name $(( $(date +%s) - start )) $rc" >> "$log"
exit $rc
