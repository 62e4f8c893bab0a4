"""The thesis's stop criterion, the one place its numbers are written.

Qiu 2022, §IV: "The stopping criterion is either the relative coverage is greater than 99%, or the
number of steps is greater than 8." Every default reads these — the engine's `StopRule`, the
trial and bench specs, the command line, and the report's fallback for a session that recorded
no stop rule — so changing the rule means changing it here, and tests/test_stop_rule.py pins both
the values and that every default follows them.
"""

TARGET_RELATIVE_COVERAGE = 0.99  # a trial is flat once relative coverage rC exceeds this
MAX_STEPS = 8  # the step budget
