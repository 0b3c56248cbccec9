#!/usr/bin/env bash
# The whole suite (the README's test command, as .ci/run runs it) RUNS times in a row, with
# BUSY processes spinning on the CPU beside it the whole time: the suite must pass every run
# on a machine that is busy with something else, as a shared CI machine is.
#
#   tools/ci_under_load.sh [RUNS [BUSY]]      defaults: 3 runs, 2 busy loops
#
# Sets up .venv first if it is missing (the same install as .ci/run). Prints each run's
# result and time, and exits non-zero if any run failed. Not part of CI: it takes RUNS times
# the suite's time, longer under the load it makes.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
busy=${2:-2}

if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]'
fi

loops=()
suite=""
stop() {
    [ ${#loops[@]} -eq 0 ] || kill "${loops[@]}" 2>/dev/null || true
    # The suite runs in a session of its own: stopping this script stops all of it.
    [ -z "$suite" ] || kill -- "-$suite" 2>/dev/null || true
}
trap stop EXIT
trap 'exit 130' INT TERM
for _ in $(seq "$busy"); do
    python3 -c 'while True: pass' &
    loops+=("$!")
done

failed=0
for i in $(seq "$runs"); do
    began=$(date +%s)
    setsid .venv/bin/python -m pytest >"/tmp/ci_under_load.$$.$i.log" 2>&1 &
    suite=$!
    if wait "$suite"; then
        verdict=passed
    else
        verdict="FAILED (exit $?)"
        failed=1
    fi
    suite=""
    took=$(( $(date +%s) - began ))
    echo "run $i of $runs with $busy busy loops: $verdict in $((took / 60)) min $((took % 60)) s;" \
        "$(grep -E '[0-9]+ (passed|failed)' "/tmp/ci_under_load.$$.$i.log" | tail -1)" \
        "(log: /tmp/ci_under_load.$$.$i.log)"
done
exit "$failed"
