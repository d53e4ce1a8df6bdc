"""The built-in vehicle: the paper's nonlinear quadrotor + an onboard attitude loop on MAVLink.

It may import the model from :mod:`gcs_regulator`, never the regulator.
"""
