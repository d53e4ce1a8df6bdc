"""The verdict built on the theory: the pre-flight check (:mod:`.check`, what it answers in
:mod:`.check_report`, the continuous linear loop it predicts with in :mod:`.linear_loop`), the
identity memo its tries share (:mod:`.memo`), the sampled loop as
flown through the hybrid exosystem and its worst cases (:mod:`.flown`, :mod:`.hybrid`,
:mod:`.period_map`, :mod:`.predictor`), its probable answer (:mod:`.probable`) and what a
verdict is asked (:mod:`.question`), the
closed-loop simulation (:mod:`.simulate`), the flight metrics it is judged by
(:mod:`.metrics`), robustness sweeps' samples (:mod:`.robustness`) and retiming
(:mod:`.retime`).  Pure, no I/O; it may import :mod:`gcs_regulator.theory`,
:mod:`gcs_regulator.mission` and the package's errors and validation.
"""
