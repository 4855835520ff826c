"""``[foxglove]``: strict like every table, off by default, loopback by default."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from daemon.config import parse_config
from daemon.foxglove import FoxgloveConfig, parse_listen
from drivers.tables import ConfigError

EXAMPLE = Path(__file__).resolve().parents[2] / "systemd" / "memsnav.example.toml"


def test_off_and_on_loopback_by_default() -> None:
    config = parse_config("")
    assert not config.foxglove.enabled and config.foxglove.listen == "127.0.0.1:8765"
    on = parse_config('[foxglove]\nenabled = true\nlisten = "[::1]:9000"\n').foxglove
    assert on.enabled and parse_listen(on.listen) == ("::1", 9000)


@pytest.mark.parametrize(
    ("table", "named"),
    [
        ('listen = "8765"', "expected HOST:PORT"),
        ('listen = "localhost:99999"', "expected HOST:PORT"),
        ("queue_size = 0", "queue_size"),
        ("port = 8765", "port"),  # unknown key: it is listen
    ],
)
def test_bad_tables_are_refused_naming_the_key(table: str, named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        parse_config(f"[foxglove]\n{table}\n")


def test_example_documents_every_key() -> None:
    text = EXAMPLE.read_text()
    assert re.search(r"^# \[foxglove\]", text, re.M)
    for f in dataclasses.fields(FoxgloveConfig):
        assert re.search(rf"^#? ?{f.name} = ", text, re.M), f.name
