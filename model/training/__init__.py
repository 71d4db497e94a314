"""Seg2Reg training: YAML config, data sources and targets, the loop (``seg2reg train``)."""
