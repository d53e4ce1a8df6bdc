"""Missions as data and as files: the :class:`~.core.Mission` type (:mod:`.core`), mission and
vehicle TOML (:mod:`.toml_file`), QGroundControl ``.plan`` (:mod:`.qgc_plan`), the
``QGC WPL 110`` ``.waypoints`` text (:mod:`.waypoints_file`), the conversions among them
(:mod:`.convert`), the geodetic placement (:mod:`.geodesy`, pymap3d) and the missions shipped
inside the package (:mod:`.examples`).  Files are read and written here, nothing else: it may import
:mod:`gcs_regulator.theory` and the package's errors and validation.
"""
