"""The unit passes `systemd-analyze verify` silently and scores <= 3.0 on `security`."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
UNITS = REPO / "systemd"
INSTALLED_PREFIX = "/opt/memsnav/venv/bin/memsnav"


def _analyze() -> str:
    found = shutil.which("systemd-analyze")
    if found is None:
        pytest.fail("systemd-analyze is not installed (apt-get install systemd, or ./dev setup)")
    return found


def _unit_for_here(tmp_path: Path, name: str) -> Path:
    # verify needs ExecStart binaries that exist: point them at this checkout's venv.
    memsnav = Path(sys.executable).with_name("memsnav")
    assert memsnav.exists(), f"{memsnav} missing: install the package (./dev setup)"
    text = (UNITS / name).read_text().replace(INSTALLED_PREFIX, str(memsnav))
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["memsnav.service", "memsnav-pps-ldattach@.service"])
def test_verify_prints_nothing(tmp_path: Path, name: str) -> None:
    unit = _unit_for_here(tmp_path, name)
    target = unit.with_name("memsnav-pps-ldattach@navgps.service") if "@" in name else unit
    if target != unit:
        target.write_text(unit.read_text())
    result = subprocess.run(
        [_analyze(), "verify", str(target)], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0
    assert result.stdout + result.stderr == ""


def test_security_exposure_at_most_3(tmp_path: Path) -> None:
    unit = _unit_for_here(tmp_path, "memsnav.service")
    result = subprocess.run(
        [_analyze(), "security", "--offline=yes", str(unit)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    found = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", result.stdout)
    assert found, result.stdout + result.stderr
    assert float(found.group(1)) <= 3.0


def test_unit_has_the_required_settings() -> None:
    text = (UNITS / "memsnav.service").read_text()
    for line in (
        "Type=notify", "WatchdogSec=", "Restart=on-failure", "ProtectSystem=strict",
        "ReadWritePaths=/var/lib/memsnav", "SupplementaryGroups=dialout", "NoNewPrivileges=yes",
        "DeviceAllow=char-ttyUSB rw", "DeviceAllow=char-pps r",
    ):  # fmt: skip
        assert re.search(rf"^{re.escape(line)}", text, re.M), line


def test_install_script_parses() -> None:
    subprocess.run(["bash", "-n", str(UNITS / "install.sh")], check=True)
