"""The semantic traversability estimator and the baselines it is compared with."""
