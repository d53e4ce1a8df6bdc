"""The paper's mathematics: the quadrotor and its linearisation (:mod:`.model`, :mod:`.plants`,
:mod:`.vehicle`), the frames (:mod:`.frames`), the Bézier segments and their exosystem
(:mod:`.bezier`, :mod:`.exosystem`), the regulator design (:mod:`.design`: K, the Francis
equations → Π, Γ, L), the disturbance model and its observer (:mod:`.disturbance`,
:mod:`.known_drag`), the dwell-time formulas (:mod:`.dwell`) and the compiled right-hand sides
(:mod:`.kernels`).  Pure: arrays and frozen dataclasses in and out, no I/O; it imports only
:mod:`gcs_regulator.errors` and :mod:`gcs_regulator.validate` from the rest of the package.
"""
