"""Reports: what the apps write for people to read, from results mappings and run folders.

- :mod:`torchdh.reports.tables`: Table 1's layout (``results.md``), the one place of the policy
  and agent labels, metric columns and backend order.
- :mod:`torchdh.reports.figures`: the PNG figures of a training run (``write_figures``).
- :mod:`torchdh.reports.summary`: a sweep's table over seeds with 95 % intervals (``summarize.py``).
"""

from torchdh.reports.figures import network_layout, write_figures
from torchdh.reports.summary import summarize_runs, summarize_sweep, summary_markdown
from torchdh.reports.tables import POLICY_LABELS, agent_label, policy_labels, results_table

__all__ = [
    "POLICY_LABELS", "agent_label", "policy_labels", "results_table", "summarize_runs", "summarize_sweep",
    "summary_markdown", "network_layout", "write_figures",
]  # fmt: skip
