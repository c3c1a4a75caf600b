"""The validation study: campaign → likelihood → hypothesis tests → decisions → records → outputs.

* :func:`run_study` — the whole study into a folder (``results.json``, ``report.html``);
* :func:`calibrate_study` — calibrate a study's abstract model first (``[calibration]``), for run_study;
* :func:`analyse_campaign` / :func:`analyse_metric` — the statistics of a campaign or of one array d;
* :class:`AnalysisOptions` — the statistical options, validated when built;
* :class:`StudyResult` and the records of :mod:`bayesval.study.records` — what every output reads;
  :meth:`StudyResult.summary` gives the numbers as an ``xarray.Dataset`` (test_case × metric);
* :func:`load_results` — read and validate a ``results.json``.
"""

from bayesval.study.analyse import analyse_campaign, analyse_metric, campaign_d
from bayesval.study.options import AnalysisOptions
from bayesval.study.records import MetricRecord, StudyInfo, StudyResult, TestCaseRecord
from bayesval.study.results_json import load_results, write_results
from bayesval.study.run import calibrate_study, run_study

__all__ = ["AnalysisOptions", "MetricRecord", "StudyInfo", "StudyResult", "TestCaseRecord",
           "analyse_campaign", "analyse_metric", "calibrate_study", "campaign_d", "load_results", "run_study",
           "write_results"]
