# Shared by the test scripts that start runs in the background; sourced after
# `set -euo pipefail`.

# A failed check must not leave its background runs going (at nice 0 they
# would slow whatever the machine runs next): stop what is left on exit. A
# drumseg run or batch takes SIGTERM as a clean stop (a batch passes it on).
trap 'kill -TERM $(jobs -p) 2> /dev/null || true' EXIT

# wait_until CMD...: runs CMD every 0.05 s until it succeeds, for up to 30 s
# (then goes on: the check that follows says what is missing).
wait_until() {
  for _ in $(seq 1 600); do
    "$@" 2> /dev/null && return
    sleep 0.05
  done
}
