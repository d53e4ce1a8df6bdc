"""The verdict built on the theory: the pre-flight check (:mod:`.check`), the sampled loop as
flown and its worst cases (:mod:`.flown`, :mod:`.period_map`, :mod:`.predictor`), the
closed-loop simulation (:mod:`.simulate`), the flight metrics it is judged by
(:mod:`.metrics`), robustness sweeps' samples (:mod:`.robustness`) and retiming
(:mod:`.retime`).  Pure, no I/O; it may import :mod:`gcs_regulator.theory`,
:mod:`gcs_regulator.mission` and the package's errors and validation.
"""
