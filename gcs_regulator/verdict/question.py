"""What a verdict is asked, as plain values the command lines can name without importing the
numerics: the answers a gate can judge by, the probable answer's default confidence, and the
survey hover the question from the ground starts its mission from (docs/theory.md §7h)."""

#: the answers a verdict can be given by (``check --gate``, ``fly --gate``)
GATES = ("probable", "worst-case")
#: the confidence the probable answer is given at by default
DEFAULT_CONFIDENCE = 0.95
#: the take-off's hover before the mission (s after the climb, ``fly --survey-s``): the
#: disturbance estimate converges in it, so the question from the ground starts the mission's
#: lead-in from a hover settled this long (:func:`~gcs_regulator.verdict.check.run_check`'s ``settled_s``)
SURVEY_S = 5.0
