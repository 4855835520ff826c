"""Credentials out of the recorded config text, however the TOML spells them."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from daemon.config import parse_config
from recorder.redact import REDACTED

SECRET = "Tr0ub4dor&3-horse"  # appears nowhere else in the configs below

HEADER = "# the van's config\n"
TABLES = """
[daemon]
vehicle = "van"
[devices.imu]
protocol = "rga300ca"
port = "/dev/navimu"
baud = 38400
"""


@pytest.mark.parametrize(
    ("mqtt", "kept_as_written"),
    [
        (f'[mqtt]\nusername = "car"\npassword = "{SECRET}"  # from the fleet vault\n', True),
        (f"[mqtt]\npassword = '{SECRET}'\n", True),  # a literal string
        (f'[mqtt]\n"password" = "{SECRET}"\n', True),  # a quoted key
        (f'mqtt.password = "{SECRET}"\n', True),  # a dotted key at the top
        ('[mqtt]\npassword = "Tr0ub4dor\\u00263-horse"\n', True),  # an escape in the value
        # a commented-out old password
        (f'[mqtt]\n# password = "{SECRET}"  (the old one)\npassword = "x{SECRET}y"\n', True),
        (f'mqtt = {{ host = "broker", password = "{SECRET}" }}\n', True),  # an inline table
        (f'[mqtt]\npassword = """\n{SECRET}"""\n', False),  # a multi-line string
        (f'[mqtt]\npassword = "{SECRET}"\nkey_password = "{SECRET}!"\n', True),
    ],
)
def test_no_credential_in_the_recorded_text(mqtt: str, kept_as_written: bool) -> None:
    text = HEADER + mqtt + TABLES  # the [mqtt] part first: a dotted key must be at the top
    original = tomllib.loads(text)
    config = parse_config(text, "van.toml")
    assert config.mqtt.password is not None and "horse" in config.mqtt.password  # still used
    assert "horse" not in config.text  # ... but not recorded, in any spelling
    recorded = tomllib.loads(config.text)  # what replay parses
    assert recorded["mqtt"]["password"] == REDACTED
    for key in ("daemon", "devices"):
        assert recorded[key] == original[key]  # everything else as it was
    assert config.text.startswith("# the van's config") == kept_as_written
    assert parse_config(config.text).devices == config.devices  # replays the same


def test_a_config_without_credentials_is_recorded_as_written() -> None:
    text = HEADER + TABLES + '[mqtt]\nusername = "car"\npassword_file = "/etc/mqtt.password"\n'
    assert parse_config(text).text == text  # the file's path is no secret


def test_recover_redacts_the_credentials_of_an_older_recording(tmp_path: Path) -> None:
    # a recording made before the redaction: the password in metadata and attachment
    from mcap.reader import make_reader

    from recorder.recovery import recover
    from recorder.writer import FileWriter, write_item
    from tests.recorder import samples

    text = HEADER + f'[mqtt]\nusername = "car"\npassword = "{SECRET}"\n' + TABLES
    old = tmp_path / "old.mcap"
    with old.open("wb") as f:
        w = FileWriter(
            f, to_utc=lambda ns: samples.UTC0 + ns,
            metadata={"config": {"source": "van.toml", "text": text}},
            attachments={"van.toml": text.encode()},
        )  # fmt: skip
        for i in range(20):
            write_item(w, samples.kill_item(i, 10**9 + i * 10**6))
        w.flush()  # then killed: no summary, no footer
    assert SECRET.encode() in old.read_bytes()
    out = tmp_path / "recovered.mcap"
    report = recover(old, out)
    assert report.messages == 40 and report.attachments == 1  # two messages an item
    assert b"horse" not in out.read_bytes()
    with out.open("rb") as f:
        reader = make_reader(f)
        config = next(m for m in reader.iter_metadata() if m.name == "config").metadata
        attachment = next(iter(reader.iter_attachments()))
    assert tomllib.loads(config["text"])["mqtt"]["password"] == REDACTED
    assert config["source"] == "van.toml" and config["text"].startswith(HEADER)
    assert attachment.data.decode() == config["text"]
