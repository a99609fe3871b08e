"""Experiments: the paper's comparison table, each row trained or run by egotrav and scored by evaluate."""
