"""The vehicle as flown, from a flight log's arrays: the attitude loop's fit per axis
(:mod:`.inner_loop`), the floors the verdict counts — the estimate's noise, the gusts and the
drift (:mod:`.floors`) — and the whole identification (:mod:`.fit`).  Pure: arrays in, fits
out; it may import :mod:`gcs_regulator.mission`, :mod:`gcs_regulator.theory` and the errors.
"""
