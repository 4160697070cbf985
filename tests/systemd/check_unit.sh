#!/bin/sh
# Checks a configured unit (flexctl.service, flexctl-web.service) with systemd's own tools, ExecStart pointing at the
# built binary (so `verify` finds the executables):
#   check_unit.sh verify   UNIT INSTALLED_BIN BUILT_BIN
#   check_unit.sh security UNIT INSTALLED_BIN BUILT_BIN MAX_EXPOSURE
# verify: exit 0 and no diagnostics about the unit. security: the "Overall exposure level"
# of `systemd-analyze security --offline=yes` at most MAX_EXPOSURE.
set -eu
mode=$1 unit=$2 installed=$3 built=$4
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
name=$(basename "$unit")
# Every "<bindir>/flexctl " (ExecStart, ExecStopPost) becomes the built binary.
sed "s|$installed |$built |g" "$unit" > "$dir/$name"
if ! grep -q "^ExecStart=$built " "$dir/$name"; then
  echo "ExecStart of $unit does not start $installed" >&2
  exit 1
fi
cd "$dir"
case $mode in
  verify)
    if ! out=$(systemd-analyze verify --man=no "$dir/$name" 2>&1); then
      printf '%s\n' "$out" >&2
      echo "systemd-analyze verify failed" >&2
      exit 1
    fi
    if printf '%s\n' "$out" | grep -q "$name"; then
      printf '%s\n' "$out" >&2
      echo "systemd-analyze verify reported diagnostics for the unit" >&2
      exit 1
    fi
    echo "verify: clean"
    ;;
  security)
    max=$5
    out=$(systemd-analyze security --offline=yes --no-pager "$dir/$name" 2>&1) || true
    line=$(printf '%s\n' "$out" | grep 'Overall exposure level' || true)
    if [ -z "$line" ]; then
      printf '%s\n' "$out" >&2
      echo "no 'Overall exposure level' line from systemd-analyze security" >&2
      exit 1
    fi
    score=$(printf '%s\n' "$line" | sed -n 's/.*: *\([0-9][0-9]*\.[0-9]*\).*/\1/p')
    echo "$line"
    if [ -z "$score" ] || ! awk -v s="$score" -v m="$max" 'BEGIN { exit !(s <= m) }'; then
      printf '%s\n' "$out" | grep -E '^ *✗' >&2 || true
      echo "exposure $score exceeds $max" >&2
      exit 1
    fi
    ;;
  *)
    echo "unknown mode $mode" >&2
    exit 2
    ;;
esac
