"""Offline analysis of runs: ``ppcdm sim`` CSVs and daemon recordings, figures and a report page.

* :mod:`ppcdm_ctrl.tools.analysis.run_data` loads either kind of run into one in-memory form
  (:class:`~ppcdm_ctrl.tools.analysis.run_data.RunData`: SI units, radians) and computes its
  metrics;
* :mod:`ppcdm_ctrl.tools.analysis.figures` draws the paper-style PNG figures (matplotlib, headless);
* :mod:`ppcdm_ctrl.tools.analysis.html_page` writes the HTML page that holds them and the metrics.

Nothing here is imported by the rig daemon; ``ppcdm report`` imports it inside its handler.
"""
