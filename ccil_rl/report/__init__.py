"""Tables and plots from the committed raw results: ``python -m ccil_rl.report [results/]``.

Reads every ``results/<name>.json`` (written by ``python -m ccil_rl``; schema in :mod:`ccil_rl.schema`), the
random-policy references in ``results/references/``, the diagnostics' records (``python -m ccil_rl.diagnose``;
their tables are in :mod:`ccil_rl.diagnose.records`) and the benchmark outputs in ``results/benchmarks/``; writes
``results/README.md`` (the full report), ``results/returns.png`` (per-task means with 95% bootstrap CIs),
``results/normalized.png`` (normalised scores across tasks), the robustness and model-selection figures and, where
``results/curves/`` holds data-efficiency curves (``python -m ccil_rl.data_curves``), ``results/curves.png``, and
refreshes the project README's results and performance sections between their markers. The output depends on the
JSON alone: running it twice changes nothing.

Modules: ``published`` (the paper's numbers), ``markdown`` (tables from declared columns), ``names``,
``load``, ``scores`` (normalisation), ``summary`` (the main table and lines under it), ``paper_vs_ours`` (both sides' normalised scores), ``bounded`` (success,
median return and diverged share where a task declares divergence), ``tables`` (labels,
robustness, certificates, selection, provenance), ``records`` (the benchmark table), ``data_curves`` (the
data-efficiency curves' figure and findings), ``plots`` and ``document`` (assembly and the command line). This package
re-exports their public names, ``data_curves`` aside (``ccil_rl.report.data_curves``).
"""
from ccil_rl.report.document import full_report, main, readme_section, update_readme
from ccil_rl.report.load import load_records, load_reference, load_results
from ccil_rl.report.markdown import Column, render
from ccil_rl.report.names import NAMES
from ccil_rl.report.plots import plot_normalised, plot_returns, plot_robustness, plot_selection, save_figure
from ccil_rl.report.published import PUBLISHED, PUBLISHED_SUCCESS
from ccil_rl.report.records import performance_markdown
from ccil_rl.report.scores import expert_score, normalised, normalised_scores
from ccil_rl.report.summary import (TABLE_LEGEND, final_success_lines, main_table, per_seed_lines, racing_lines,
                                    summary_lines, verdicts)
from ccil_rl.report.tables import (certificate_table, label_table, machines, provenance, robustness_table,
                                   selection_table)

__all__ = [
    "Column", "NAMES", "PUBLISHED", "PUBLISHED_SUCCESS", "TABLE_LEGEND", "certificate_table", "expert_score",
    "final_success_lines", "full_report", "label_table", "load_records", "load_reference", "load_results", "machines",
    "main", "main_table", "normalised", "normalised_scores", "per_seed_lines", "performance_markdown",
    "plot_normalised", "plot_returns", "plot_robustness", "plot_selection", "provenance", "racing_lines",
    "readme_section", "render", "robustness_table", "save_figure", "selection_table", "summary_lines",
    "update_readme", "verdicts",
]
