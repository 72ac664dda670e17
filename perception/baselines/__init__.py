"""Baseline and oracle estimators; importing this package registers them."""

from perception.baselines import fpfh, oracle, ppf  # noqa: F401
