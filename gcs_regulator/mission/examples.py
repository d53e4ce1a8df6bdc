"""The missions and vehicle files shipped inside the package (``gcs_regulator/data/missions``,
the repository's ``missions/``), by name: what ``gcs_regulator.example_mission`` loads."""

from __future__ import annotations

from importlib.resources import files

from ..errors import InputError


def example_names(kind: str = "missions") -> list[str]:
    """The shipped files of ``kind`` ("missions", or "vehicles"), by name without extension."""
    root = shipped() / ("vehicles" if kind == "vehicles" else "")
    return sorted(p.name.rsplit(".", 1)[0] for p in root.iterdir() if p.name.endswith((".toml", ".plan")))


def shipped():
    """The folder of shipped missions (its ``vehicles/`` beside them), inside the package."""
    return files("gcs_regulator") / "data" / "missions"


def example_path(kind: str, name: str):
    """The shipped mission or vehicle file ``name`` (without its extension) of ``kind``."""
    root = shipped() / ("vehicles" if kind == "vehicles" else "")
    for ext in (".toml", ".plan"):
        if (root / f"{name}{ext}").is_file():
            return root / f"{name}{ext}"
    raise InputError(f"no shipped {kind[:-1]} named {name!r}: one of {', '.join(example_names(kind))}")
