"""The review page: a person keeps or rejects each automatically labelled sample, and `train` leaves the
rejected ones out (`decisions`)."""

from egotrav.review.server import REVIEW_NAME, ReviewServer, decisions, run_review

__all__ = ["REVIEW_NAME", "ReviewServer", "decisions", "run_review"]
