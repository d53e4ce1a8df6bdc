"""The MCAP shell: the flight log's writer (:mod:`.writer`, a background thread) and its channels'
schemas (:mod:`.schemas`), a streaming reader robust to a file cut short (:mod:`.reader`) and
its repair (:mod:`.repair`), the provenance every result carries (:mod:`.provenance`) and the
live Foxglove view (:mod:`.live`, :mod:`.layout`).  It may import the theory's frames and the
errors; never ``fly``, ``replay`` or the CLI.
"""
