"""Metrics, figures and report from recorded bags."""
