"""Gaps in the tests of estimator/flags.py that mutation testing found (docs/mutation.md)."""
