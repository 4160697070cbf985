#!/bin/sh
# Builds the Debian package and checks it:
#   check_deb.sh CPACK CPACK_CONFIG VERSION SYSTEMD_SOURCE_DIR CHECK_UNIT_SH WORK_DIR
# 1. cpack writes exactly flexctl_<VERSION>_<arch>.deb;
# 2. it holds the binary, every unit of SYSTEMD_SOURCE_DIR (*.service.in, *.service) and no
#    other, the udev, sysusers and tmpfiles files, /etc/flexctl/flexctl.yaml as its only
#    conffile and the docs; its maintainer scripts are executable and enable or start nothing;
# 3. systemd-analyze verify is clean on every unit (ExecStart pointed at the packaged binary);
# 4. dpkg --root installs it into an empty root (the scripts see DPKG_ROOT): the service user in
#    the DAQ group, its directories owned by it, no unit enabled; removal leaves the conffile
#    and nothing else of the package (the user, which Debian keeps, and deb-systemd-helper's
#    record for the purge aside); purge removes the conffile and that record.
set -eu
cpack=$1 config=$2 version=$3 systemd_dir=$4 check_unit=$5 work=$6
fail() { echo "check_deb: $*" >&2; exit 1; }

rm -rf "$work"
mkdir -p "$work"
"$cpack" --config "$config" -B "$work" > "$work/cpack.log" 2>&1 || { cat "$work/cpack.log" >&2; fail "cpack failed"; }
arch=$(dpkg --print-architecture)
deb=$work/flexctl_${version}_${arch}.deb
[ -f "$deb" ] || fail "no $deb; cpack wrote: $(ls "$work"/*.deb 2>/dev/null || echo nothing)"
[ "$(ls "$work"/*.deb | wc -l)" -eq 1 ] || fail "more than one package: $(ls "$work"/*.deb)"
echo "package: $(basename "$deb")"

# ---- contents ------------------------------------------------------------------------------
dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./|/|' > "$work/contents"
for f in /usr/bin/flexctl /lib/udev/rules.d/91-flexctl-comedi.rules \
         /usr/lib/sysusers.d/flexctl.conf /usr/lib/tmpfiles.d/flexctl.conf \
         /etc/flexctl/flexctl.yaml /usr/share/doc/flexctl/README.md \
         /usr/share/flexctl/presets/lab-rig.yaml; do
  grep -qx "$f" "$work/contents" || fail "$f is not in the package"
done
expected_units=$(cd "$systemd_dir" && ls *.service.in *.service 2> /dev/null | sed 's/\.in$//' | sort)
packaged_units=$(grep '^/lib/systemd/system/.' "$work/contents" | sed 's|.*/||' | sort)
[ -n "$expected_units" ] || fail "no units in $systemd_dir"
[ "$expected_units" = "$packaged_units" ] ||
  fail "units in the package ($packaged_units) are not those of systemd/ ($expected_units)"
if grep -E '^/(usr/local|home|root|tmp|work)/' "$work/contents"; then
  fail "the package installs outside the Debian layout"
fi
mkdir "$work/control"
dpkg-deb -e "$deb" "$work/control"
[ "$(cat "$work/control/conffiles")" = /etc/flexctl/flexctl.yaml ] ||
  fail "conffiles is not exactly /etc/flexctl/flexctl.yaml: $(cat "$work/control/conffiles")"
for s in postinst prerm postrm; do
  [ -x "$work/control/$s" ] || fail "$s is missing or not executable"
  sh -n "$work/control/$s" || fail "$s is not valid sh"
  if grep -nE '(deb-systemd-helper|systemctl)[^#]* (enable|start|restart)\b|deb-systemd-invoke[^#]* (start|restart)' \
       "$work/control/$s"; then
    fail "$s enables or starts a unit"
  fi
done
echo "contents: ok ($(wc -l < "$work/contents") entries, units: $(echo $packaged_units))"

# ---- the units -------------------------------------------------------------------------------
mkdir "$work/extract"
dpkg-deb -x "$deb" "$work/extract"
for unit in $packaged_units; do
  sh "$check_unit" verify "$work/extract/lib/systemd/system/$unit" /usr/bin/flexctl \
    "$work/extract/usr/bin/flexctl" > "$work/verify-$unit.log" 2>&1 ||
    { cat "$work/verify-$unit.log" >&2; fail "systemd-analyze verify of $unit"; }
done
echo "systemd-analyze verify: clean"

# ---- install, remove, purge in a scratch root --------------------------------------------------
root=$work/root
mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates"
: > "$root/var/lib/dpkg/status"
: > "$root/var/lib/dpkg/available"
# Files, links and directories of the root, dpkg's own database left out.
snapshot() { (cd "$root" && find . -mindepth 1 -not -path './var/lib/dpkg*' | sed 's|^\.||' | sort); }
dpkg_root() {
  dpkg --root="$root" --force-script-chrootless --force-depends --log=/dev/null "$@" \
    > "$work/dpkg.log" 2>&1 || { cat "$work/dpkg.log" >&2; fail "dpkg $*"; }
}
snapshot > "$work/before"
dpkg_root -i "$deb"
snapshot > "$work/installed"
grep -q '^flexctl:[^:]*:[0-9]*:[0-9]*:[^:]*:/var/lib/flexctl:' "$root/etc/passwd" ||
  fail "no flexctl user with home /var/lib/flexctl in the root's /etc/passwd"
grep -Eq '^iocard:[^:]*:[0-9]+:(.*,)?flexctl(,.*)?$' "$root/etc/group" ||
  fail "flexctl is not in the DAQ group iocard"
uid=$(sed -n 's/^flexctl:[^:]*:\([0-9]*\):.*/\1/p' "$root/etc/passwd")
for d in /var/lib/flexctl /run/flexctl; do
  [ "$(stat -c %u "$root$d")" = "$uid" ] || fail "$d is not owned by the flexctl user"
done
if [ -n "$(find "$root/etc" -path '*systemd/system/*.wants/*' 2> /dev/null)" ]; then
  fail "a unit was enabled on install"
fi
echo "install: user, group and directories created, nothing enabled"

# What may stay after removal besides the conffile: the accounts (Debian never deletes a system
# user) and deb-systemd-helper's record of the units, which the purge needs.
kept='^/etc/(passwd|group|shadow|gshadow|\.pwd\.lock)$|^/var/lib/systemd/deb-systemd-helper-[a-z]+/'
leftovers() {
  comm -13 "$work/before" "$1" | while read -r p; do
    [ -d "$root$p" ] && [ ! -L "$root$p" ] && continue
    printf '%s\n' "$p"
  done | grep -Ev "$kept" || true
}
dpkg_root -r flexctl
snapshot > "$work/removed"
left=$(leftovers "$work/removed")
[ "$left" = /etc/flexctl/flexctl.yaml ] || fail "after removal, expected only the conffile, found: $left"
for d in /var/lib/flexctl /run/flexctl /usr/share/doc/flexctl /lib/systemd/system/flexctl.service; do
  [ ! -e "$root$d" ] || fail "$d is still there after removal"
done
echo "remove: only /etc/flexctl/flexctl.yaml left"

dpkg_root -P flexctl
snapshot > "$work/purged"
left=$(leftovers "$work/purged")
[ -z "$left" ] || fail "after purge, found: $left"
[ ! -e "$root/etc/flexctl" ] || fail "/etc/flexctl is still there after purge"
if ls "$root"/var/lib/systemd/deb-systemd-helper-*/* > /dev/null 2>&1; then
  fail "deb-systemd-helper state left after purge: $(ls "$root"/var/lib/systemd/deb-systemd-helper-*/*)"
fi
echo "purge: nothing of the package left"
