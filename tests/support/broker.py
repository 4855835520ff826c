"""A real mosquitto on a free loopback port for tests: ``broker`` fixture helpers.

The broker itself is :class:`memsnav.mosquitto.Broker` (``memsnav demo`` uses
the same one).  A test that needs MQTT fails, never skips, when mosquitto is
not installed: the message says how to install it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from memsnav.mosquitto import Broker, BrokerMissingError, free_port

__all__ = ["Broker", "broker_at", "free_port"]


def broker_at(directory: Path) -> Iterator[Broker]:
    """Start a broker with its config and log in ``directory``; stop it afterwards."""
    try:
        broker = Broker(directory)
    except BrokerMissingError as exc:
        pytest.fail(str(exc))
    with broker:
        yield broker
