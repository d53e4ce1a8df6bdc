"""The MAVLink shell: pymavlink at the edge (:mod:`.mavlink`, the one module that imports it), the
ground side of a link — heartbeat, commands with acknowledgements, parameters, telemetry
(:mod:`.gcs`) — the stream rates kept against other stations (:mod:`.streams`), the mission
protocol (:mod:`.missions`), what each stack needs (:mod:`.profiles`), their failsafes by policy
(:mod:`.failsafes`) and the link budget (:mod:`.budget`).  It may import the mission files,
the verdict's and the theory's types, and the errors; never ``fly``, ``replay`` or the CLI.
"""
