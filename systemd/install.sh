#!/usr/bin/env bash
# Install memsnav as a systemd service on the vehicle computer (run as root from a checkout):
#   sudo systemd/install.sh            # venv in /opt/memsnav/venv, user memsnav, config, units
# Idempotent: re-running upgrades the package and keeps an existing /etc/memsnav/memsnav.toml.
# Environment: PREFIX (default /opt/memsnav), PYTHON (default python3), NO_START=1 to not start.
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$(pwd)
PREFIX=${PREFIX:-/opt/memsnav}
PYTHON=${PYTHON:-python3}
CONF_DIR=/etc/memsnav
say() { printf '[install] %s\n' "$*" >&2; }

[ "$(id -u)" = 0 ] || { say "run as root (sudo $0)"; exit 1; }

say "user and group memsnav (in dialout for the serial ports)"
getent group memsnav >/dev/null || groupadd --system memsnav
id memsnav >/dev/null 2>&1 || useradd --system --gid memsnav --groups dialout \
    --home-dir /var/lib/memsnav --no-create-home --shell /usr/sbin/nologin memsnav
usermod -a -G dialout memsnav

say "virtual env $PREFIX/venv"
mkdir -p "$PREFIX"
[ -x "$PREFIX/venv/bin/python" ] || "$PYTHON" -m venv "$PREFIX/venv"
"$PREFIX/venv/bin/python" -m pip install -q --upgrade pip
# setuptools builds in the checkout's build/ and packs whatever is there: a module
# since removed from the source would be installed again
rm -rf "$SRC/build"
"$PREFIX/venv/bin/python" -m pip install -q "$SRC"
mkdir -p "$PREFIX/docs" && cp "$SRC"/docs/*.md "$PREFIX/docs/"

say "configuration $CONF_DIR/memsnav.toml"
install -d -m 0750 -o root -g memsnav "$CONF_DIR"
if [ ! -f "$CONF_DIR/memsnav.toml" ]; then
    install -m 0640 -o root -g memsnav systemd/memsnav.example.toml "$CONF_DIR/memsnav.toml"
    say "edit $CONF_DIR/memsnav.toml (vehicle, ports, broker) before starting"
else
    say "keeping the existing $CONF_DIR/memsnav.toml"
fi
"$PREFIX/venv/bin/memsnav" check-config "$CONF_DIR/memsnav.toml" || say "the config does not validate yet"

say "state and log directories"
install -d -m 0750 -o memsnav -g memsnav /var/lib/memsnav /var/lib/memsnav/recordings /var/log/memsnav

say "udev rules and systemd units"
install -d -m 0755 /etc/udev/rules.d /etc/systemd/system  # absent where udev/systemd never ran
install -m 0644 systemd/70-memsnav.rules /etc/udev/rules.d/70-memsnav.rules
sed "s#/opt/memsnav#$PREFIX#g" systemd/memsnav.service > /etc/systemd/system/memsnav.service
install -m 0644 systemd/memsnav-pps-ldattach@.service /etc/systemd/system/
if command -v udevadm >/dev/null; then udevadm control --reload && udevadm trigger --subsystem-match=tty || true; fi
if [ -d /run/systemd/system ]; then
    systemctl daemon-reload
    systemctl enable memsnav.service
    [ -n "${NO_START:-}" ] || systemctl restart memsnav.service
    say "status: systemctl status memsnav; logs: journalctl -u memsnav -f"
else
    say "systemd is not running here: units installed, not started"
fi
