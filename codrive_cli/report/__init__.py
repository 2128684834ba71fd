"""Reports over finished runs: the paper's Table II as Markdown / LaTeX / CSV, plots, and report.md.

    report = make_report("results/paper_table2")     # -> results/paper_table2/report/report.md
"""

from codrive_cli.report.build import Report, ReportError, make_report
from codrive_cli.report.collect import Results, load_results
from codrive_cli.report.table import DEFAULT_METRICS, METRICS, table2

__all__ = ["DEFAULT_METRICS", "METRICS", "Report", "ReportError", "Results", "load_results", "make_report", "table2"]
