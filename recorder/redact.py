"""Credentials out of the config text that a recording keeps.

The daemon records its configuration (metadata ``config.text`` and the TOML
attachment) so that a drive can be replayed with the settings it was made
with; ``daemon.config.parse_config`` redacts it as it reads it, and
:func:`redact_recorded_config` does it for what ``recover`` copies from a
recording made before that.  The MQTT password and the TLS key passphrase are not settings a replay
needs, and a recording travels much further than ``/etc/memsnav``: their
values are replaced by :data:`REDACTED`.

The text is kept as written (comments, order) where possible: each
``password = ...`` line (commented out too: an old password) gets the
placeholder and every literal occurrence of a secret goes.  The result must
parse to the same tables with the placeholder in the secrets' places; when it
does not (a multi-line string), the tables themselves are written out as TOML
instead, secrets replaced.
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Mapping
from typing import Any

REDACTED = "<redacted>"
SECRET_KEYS = (("mqtt", "password"), ("mqtt", "key_password"))
_SECRET_LINE = re.compile(
    r"""^(\s*(?:#\s*)?(?:mqtt\s*\.\s*)?["']?(?:password|key_password)["']?\s*=\s*).*$""", re.M
)
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def redact_config_text(text: str, table: Mapping[str, Any]) -> str:
    """``text`` (which parsed to ``table``) with the values of :data:`SECRET_KEYS` redacted."""
    secrets = [v for v in (_get(table, path) for path in SECRET_KEYS) if isinstance(v, str)]
    if not secrets:
        return text
    expected = _redacted_table(table)
    redacted = _SECRET_LINE.sub(lambda m: f'{m.group(1)}"{REDACTED}"', text)
    for secret in secrets:
        redacted = redacted.replace(secret, REDACTED)
    if _parses_to(redacted, expected):
        return redacted
    dumped = "# memsnav: the configuration, credentials redacted (its layout was not kept)\n"
    dumped += "\n".join(_toml_lines(expected, ())) + "\n"
    if _parses_to(dumped, expected) and not any(secret in dumped for secret in secrets):
        return dumped
    return "# memsnav: the configuration is not recorded: its credentials could not be redacted\n"


def redact_recorded_config(text: str) -> str:
    """A config text as found in a recording: redacted if it is TOML, else as it is."""
    try:
        table = tomllib.loads(text)
    except (ValueError, RecursionError):
        return text  # not a config (or not one the daemon would have started with)
    return redact_config_text(text, table)


def _get(table: Mapping[str, Any], path: tuple[str, ...]) -> Any:
    value: Any = table
    for key in path:
        if not isinstance(value, Mapping):
            return None
        value = value.get(key)
    return value


def _redacted_table(table: Mapping[str, Any]) -> dict[str, Any]:
    copy = {k: dict(v) if isinstance(v, Mapping) else v for k, v in table.items()}
    for path in SECRET_KEYS:
        parent = _get(copy, path[:-1])
        if isinstance(parent, dict) and isinstance(parent.get(path[-1]), str):
            parent[path[-1]] = REDACTED
    return copy


def _parses_to(text: str, expected: Mapping[str, Any]) -> bool:
    try:
        return tomllib.loads(text) == expected
    except tomllib.TOMLDecodeError:
        return False


def _toml_lines(table: Mapping[str, Any], name: tuple[str, ...]) -> list[str]:
    plain = {k: v for k, v in table.items() if not isinstance(v, Mapping)}
    lines = [f"[{'.'.join(map(_key, name))}]"] if name and plain else []
    lines += [f"{_key(k)} = {_value(v)}" for k, v in plain.items()]
    for key, sub in table.items():
        if isinstance(sub, Mapping):
            lines += _toml_lines(sub, (*name, key))
    return lines


def _key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _string(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return repr(value)  # int, float (finite: the config refuses nan and inf)


def _string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a TOML basic string
