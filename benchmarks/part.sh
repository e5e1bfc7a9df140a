# Sourced by the gpu_bench*.sh scripts, after they set `out` (the output folder) and `budget`
# (the call's seconds).
#
# part LIMIT NAME COMMAND...: run COMMAND under min(LIMIT, time left of the budget), its
# output in $out/NAME.txt; skipped when under 20 s are left.
part() {
  local limit=$1 name=$2 left=$((budget - SECONDS))
  shift 2
  [ "$left" -lt "$limit" ] && limit=$left
  if [ "$limit" -lt 20 ]; then echo "skipped $name: ${left}s left" | tee "$out/$name.txt"; return; fi
  echo "== $name (limit ${limit}s, at ${SECONDS}s)"
  timeout "$limit" "$@" 2>&1 | tee "$out/$name.txt"
}
