#!/bin/bash
# Install ppcdm.service the way docs/systemd.md does, inside a throw-away systemd guest
# (../shared/tools/systemd-guest), with the demo's drop-in; guest_checks.py writes the config.
#
#   install_in_guest.sh REPO HOST_PYTHON
#
# REPO: the checkout (read-only in the guest). HOST_PYTHON: the python of the checkout's venv,
# whose packages the service's venv uses: the guest has no network to pip-install them, and a
# venv made from a python under /root cannot be executed by User=ppcdm (203/EXEC), nor seen
# at all under ProtectHome=yes. So the service gets its own venv from /usr/bin/python3 (as
# the docs say) that imports the checkout venv's site-packages (same CPython ABI, checked).
set -euo pipefail
repo=$1
host_python=$2

# --- the demo's bus: udp_multicast on an interface-local IPv6 group needs a multicast-capable
# interface; the guest's network namespace has only lo, without the multicast flag
# (docs/systemd.md, "The demo")
ip link set lo multicast on
ip -6 route add multicast ff11::/16 dev lo table local 2>/dev/null || true

# --- user and groups (docs/systemd.md, "User and groups")
groupadd --system ppcdm
groupadd --system ppcdm-op
useradd --system --gid ppcdm --home-dir /var/lib/ppcdm --no-create-home \
    --shell /usr/sbin/nologin ppcdm

# --- the venv, from the system's python (docs/systemd.md, "The program")
abi() { "$1" -c 'import sysconfig; print(sysconfig.get_config_var("SOABI"))'; }
if [ "$(abi /usr/bin/python3)" != "$(abi "$host_python")" ]; then
    echo "install_in_guest: /usr/bin/python3 ($(abi /usr/bin/python3)) and $host_python" \
        "($(abi "$host_python")) differ in ABI: the service's venv cannot use the checkout's" \
        "packages" >&2
    exit 3
fi
/usr/bin/python3 -m venv --without-pip /opt/ppcdm/.venv
site=$(/opt/ppcdm/.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
host_site=$("$host_python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
# addsitedir, not a bare path: the checkout's editable install is itself a .pth file there
echo "import site; site.addsitedir('$host_site')" > "$site/ppcdm-checkout.pth"
cat > /opt/ppcdm/.venv/bin/ppcdm <<'EOF'
#!/opt/ppcdm/.venv/bin/python
import sys

from ppcdm_ctrl.cli.main import main

sys.exit(main())
EOF
chmod 0755 /opt/ppcdm/.venv/bin/ppcdm

# --- the config directory (the checks write /etc/ppcdm/rig.yaml)
install -d -m 0755 /etc/ppcdm

# --- the unit and the demo's drop-in
install -m 0644 "$repo/systemd/ppcdm.service" /etc/systemd/system/ppcdm.service
install -d -m 0755 /etc/systemd/system/ppcdm.service.d
install -m 0644 "$repo/systemd/ppcdm-demo.conf" /etc/systemd/system/ppcdm.service.d/demo.conf
systemctl daemon-reload
