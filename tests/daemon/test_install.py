"""`systemd/install.sh` run for real, twice, in a private mount namespace.

The installer creates a system user, writes /etc, /var/lib and /var/log and builds a
virtual env: here /etc, /var/lib and /var/log are overlays whose writes land in the
test's folder, so the host is untouched, and the env goes under PREFIX in that folder.
It needs root (overlay mounts), as the installer itself does.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# runs inside `unshare --mount`: the overlays, both installs, then what they left
SCRIPT = r"""
set -eu
T=$1
for dir in /etc /var/lib /var/log; do
    name=$(echo "$dir" | tr / _)
    mkdir -p "$T/up$name" "$T/work$name"
    mount -t overlay overlay -o "lowerdir=$dir,upperdir=$T/up$name,workdir=$T/work$name" "$dir"
done
PREFIX="$T/opt" NO_START=1 bash "$REPO/systemd/install.sh" 2>"$T/first.log" >/dev/null
echo "# edited on the vehicle" >>/etc/memsnav/memsnav.toml
PREFIX="$T/opt" NO_START=1 bash "$REPO/systemd/install.sh" 2>"$T/second.log" >/dev/null
getent passwd memsnav >"$T/passwd"
id -nG memsnav >"$T/groups"
stat -c '%a %U %G' /etc/memsnav/memsnav.toml /var/lib/memsnav/recordings /var/log/memsnav \
    >"$T/modes"
cp /etc/memsnav/memsnav.toml /etc/systemd/system/memsnav.service "$T/"
test -f /etc/udev/rules.d/70-memsnav.rules
test -f /etc/systemd/system/memsnav-pps-ldattach@.service
systemd-analyze verify /etc/systemd/system/memsnav.service >"$T/verify" 2>&1
"$T/opt/venv/bin/memsnav" check-config /etc/memsnav/memsnav.toml >"$T/check" 2>&1
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if os.geteuid() != 0:
        pytest.fail("the installer test runs as root (overlay mounts in a mount namespace)")
    unshare = shutil.which("unshare")
    assert unshare, "unshare (util-linux) is missing"
    here = tmp_path_factory.mktemp("install")
    (here / "host_before").write_text(_host_state())
    stale = REPO / "build" / "lib" / "fusion" / "removed_long_ago.py"
    stale.parent.mkdir(parents=True, exist_ok=True)
    stale.write_text("REMOVED = True\n")  # a module the source no longer has
    result = subprocess.run(
        [unshare, "--mount", "--propagation", "private", "bash", "-c", SCRIPT, "-", str(here)],
        env={**os.environ, "REPO": str(REPO)},
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    logs = "".join(p.read_text() for p in sorted(here.glob("*.log")))
    assert result.returncode == 0, result.stdout + result.stderr + logs
    return here


def test_the_service_user_can_read_the_serial_ports_and_not_log_in(installed: Path) -> None:
    fields = (installed / "passwd").read_text().strip().split(":")
    assert fields[0] == "memsnav" and fields[6] == "/usr/sbin/nologin"
    assert int(fields[2]) < 1000  # a system user
    assert "dialout" in (installed / "groups").read_text().split()


def test_config_recordings_and_logs_belong_where_the_unit_expects(installed: Path) -> None:
    config, recordings, logs = (installed / "modes").read_text().splitlines()
    assert config == "640 root memsnav"  # the broker password may be in it
    assert recordings == "750 memsnav memsnav" and logs == "750 memsnav memsnav"


def test_the_installed_unit_starts_the_installed_env_and_verifies(installed: Path) -> None:
    unit = (installed / "memsnav.service").read_text()
    assert f"ExecStart={installed}/opt/venv/bin/memsnav run" in unit
    assert "/opt/memsnav/" not in unit  # every path moved to PREFIX
    assert (installed / "verify").read_text() == ""


def test_the_example_config_is_installed_valid_and_kept_on_upgrade(installed: Path) -> None:
    assert "valid" in (installed / "check").read_text()
    config = (installed / "memsnav.toml").read_text()
    assert config.startswith((REPO / "systemd" / "memsnav.example.toml").read_text())
    assert config.endswith("# edited on the vehicle\n")  # the second run kept the edit
    assert "edit /etc/memsnav/memsnav.toml" in (installed / "first.log").read_text()
    assert "keeping the existing" in (installed / "second.log").read_text()


def _host_state() -> str:
    user = subprocess.run(
        ["getent", "passwd", "memsnav"], capture_output=True, text=True, check=False
    )
    paths = ("/etc/memsnav", "/etc/systemd/system/memsnav.service", "/var/lib/memsnav")
    return repr((user.stdout, [Path(p).exists() for p in paths]))


def test_a_module_removed_from_the_source_is_not_installed(installed: Path) -> None:
    site = next((installed / "opt" / "venv" / "lib").glob("python3*/site-packages"))
    assert (site / "fusion" / "navigator.py").is_file()
    assert not (site / "fusion" / "removed_long_ago.py").exists()


def test_the_host_is_untouched(installed: Path) -> None:
    assert _host_state() == (installed / "host_before").read_text()
    assert (installed / "up_etc" / "memsnav").is_dir()  # what the installer wrote went here
