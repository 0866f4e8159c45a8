"""
Reports of loads: peaks, CSV and plots, from computed outputs or a recorded outputs bag.

``load_report`` (:class:`~manip_kinematics.tools.report.load_report.LoadReport`: the CSV, the
peak report and the plots), ``peaks`` (the per-sample load series and its streaming peaks and
plot envelopes) and ``recorded`` (the same report from an outputs bag the node recorded).
``matplotlib`` is imported only when a plot is drawn.
"""

__all__: list[str] = []
