"""Stage `diagnose` (issue 6): residual evidence, effect library, ranking, report.

:mod:`.residual` (prediction and signatures), :mod:`.effects` (the library), :mod:`.rank`
(fits, BIC, greedy), :mod:`.report` (figures), :mod:`.stage` (run + artifact).
"""
