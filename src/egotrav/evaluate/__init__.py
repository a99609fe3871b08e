"""Scoring estimators against human labels, and the report people read."""
