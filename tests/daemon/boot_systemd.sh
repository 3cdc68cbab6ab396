#!/bin/sh
# Boots a real systemd (the host's, as PID 1 of a new pid and mount namespace) that starts one
# service, for tests/daemon/systemd_test.cpp: the unit as the build made it, run as it would be
# on a host. Root only. Nothing of the host changes: /run, /srv, /var/lib, /var/log and
# /etc/systemd/system are fresh inside the namespace, /etc/passwd and /etc/group are copies there
# with the omnicap user added (what systemd-sysusers would do).
#
#   boot_systemd.sh DIR UNIT
#
# DIR (a folder the test made) holds omnicapd.yaml and what it names, and becomes /srv/omnicap
# inside (PrivateTmp= hides /tmp from the service, so the config cannot stay there). A drop-in
# runs the unit's omnicapd with DIR's config and without the boot's dependencies (sysinit.target,
# the network: there is no boot here); every other setting is the unit's own. Ends when the
# test kills it (the namespace dies with its PID 1).
set -eu
dir=$1
unit=$2
if [ "${3:-}" != inner ]; then
  exec unshare --pid --fork --mount --mount-proc "$0" "$dir" "$unit" inner
fi
mount --make-rprivate /
mkdir -p "$dir/etc" "$dir/var-lib"
cp /etc/passwd /etc/group "$dir/etc/"
grep -q '^omnicap:' "$dir/etc/passwd" ||
  echo 'omnicap:x:990:990:omnicap:/var/lib/omnicap:/usr/sbin/nologin' >>"$dir/etc/passwd"
grep -q '^omnicap:' "$dir/etc/group" || echo 'omnicap:x:990:' >>"$dir/etc/group"
# Debian's own ids, should a minimal host lack the cameras' groups.
grep -q '^video:' "$dir/etc/group" || echo 'video:x:44:' >>"$dir/etc/group"
grep -q '^plugdev:' "$dir/etc/group" || echo 'plugdev:x:46:' >>"$dir/etc/group"
mount -t tmpfs tmpfs /run
mount -t tmpfs tmpfs /srv
mkdir /srv/omnicap
mount --bind "$dir" /srv/omnicap
mount --bind "$dir/etc/passwd" /etc/passwd
mount --bind "$dir/etc/group" /etc/group
mount --bind "$dir/var-lib" /var/lib
mount -t tmpfs tmpfs /var/log
mount -t tmpfs tmpfs /etc/systemd/system
exec_line=$(sed -n 's/^ExecStart=\([^ ]*\) .*/\1/p' "$unit")
cp "$unit" /etc/systemd/system/omnicapd.service
mkdir /etc/systemd/system/omnicapd.service.d
cat >/etc/systemd/system/omnicapd.service.d/test.conf <<EOF
[Unit]
DefaultDependencies=no
Wants=
After=
After=systemd-journald.socket
[Service]
ExecStart=
ExecStart=$exec_line --config /srv/omnicap/omnicapd.yaml
EOF
cat >/etc/systemd/system/omnicap-test.target <<'EOF'
[Unit]
DefaultDependencies=no
Wants=systemd-journald.socket systemd-journald.service omnicapd.service
EOF
export container=omnicap-test
exec /lib/systemd/systemd --system --unit=omnicap-test.target --log-target=console \
  --log-level=notice --show-status=no
