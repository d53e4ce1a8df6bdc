"""The tools for scale: robustness sweeps on threads or Dask (:mod:`.sweep`), campaigns of
real flights and their scoring (:mod:`.campaign`), SITL instances started and stopped by
process id (:mod:`.sitl`) and the paper's results regenerated (:mod:`.reproduce`).  It sits
above the verdict and beside ``fly`` and ``replay``: it may import everything below them
(report, plots, link, log, verdict, identify, mission, theory), never the CLI.
"""
