"""``gcs-regulator replay``: flight logs back into answers (summary, re-analysis, export, re-streaming)."""

from .analysis import FlightLog, analyse, load, reanalyse
from .export import export_csv, export_parquet, export_tlog, raw_vehicle_packets
from .streaming import stream

__all__ = [
    "FlightLog",
    "analyse",
    "load",
    "reanalyse",
    "export_csv",
    "export_parquet",
    "export_tlog",
    "raw_vehicle_packets",
    "stream",
]
