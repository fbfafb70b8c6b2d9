"""Reports: Table 1 and the appendix tables, learning curves and rollouts, as Markdown and one HTML page."""
