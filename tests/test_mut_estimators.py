"""Gaps in the tests of estimator/estimators.py that mutation testing found (docs/mutation.md)."""
