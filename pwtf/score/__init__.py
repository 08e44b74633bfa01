"""Stage `score`: execute the planned episode in the ground-truth world, judge it, report it.

* :func:`pwtf.score.execute.execute_in_world` -> :class:`pwtf.score.execute.ScoreResult`
* :func:`pwtf.score.stage.main`: metrics.json + report.html for one trial
* :mod:`pwtf.score.suite`: success table over scenes x methods (Wilson intervals)
* :mod:`pwtf.score.report`: self-contained HTML reports
"""
