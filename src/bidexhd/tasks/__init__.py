"""Task construction: demonstrations in, a task set out (paper §4.2, appendix B.1)."""
