"""Baseline and oracle estimators (registered by entry point in `perception.estimator`)."""
