"""The tools for scale: robustness sweeps on threads or Dask (:mod:`.sweep`), campaigns of
real flights — one Dask task a flight on SITL slots (:mod:`.engine`), the flight a task flies
where it lands (:mod:`.flights`), the missions drawn and the verdict scored (:mod:`.campaign`) —
SITL instances started and stopped by process id (:mod:`.sitl`) and the paper's results
regenerated (:mod:`.reproduce`).  It sits above ``fly`` and ``replay`` and may import
everything below them (report, plots, link, log, verdict, identify, mission, theory), never
the CLI.
"""
