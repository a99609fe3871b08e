"""Training the estimator on automatically labelled datasets."""
