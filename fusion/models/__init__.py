"""Sensor models shipped with memsnav: ``load_default(name)`` reads ``fusion/models/<name>.toml``.

``rga300ca-paper``: the Crossbow RGA300CA with defaults from Park & Gao (2008) Tables 1-3
(the file says, per number, which come from the paper and which memsnav chose).
"""

from __future__ import annotations

from pathlib import Path

from fusion.sensor_model import SensorModel, SensorModelError, load

MODELS_DIR = Path(__file__).resolve().parent


def names() -> list[str]:
    """The shipped model names."""
    return sorted(p.stem for p in MODELS_DIR.glob("*.toml"))


def load_default(name: str = "rga300ca-paper") -> SensorModel:
    path = MODELS_DIR / f"{name}.toml"
    if not path.is_file():
        raise SensorModelError(f"no shipped sensor model {name!r} (known: {', '.join(names())})")
    return load(path)
