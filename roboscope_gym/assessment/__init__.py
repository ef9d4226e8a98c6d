"""Assessment: skill metrics of recorded or live episodes (issue 11 builds scores, the learned scorer and
the reports on these)."""
