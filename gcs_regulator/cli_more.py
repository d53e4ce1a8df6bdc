"""Subcommands beyond design/check (sim, fly, replay, reproduce, plan) — registered here
so :mod:`gcs_regulator.cli` stays short."""

from __future__ import annotations


def add_subcommands(sub) -> None:
    pass
