"""The ``distoxcal`` command line: git's shape, verbs on files and ``<noun> <verb>`` for the store.

Exit codes: 0 success; 1 the work failed (an engine refusal, an I/O error); 2 bad input (usage,
a bad file or option); 3 computed, but the calibration did not converge.
"""
