"""`egotrav campaign`: many recordings to one training set: each recording's poses, then its labels, resumable,
locally or on Ray, with campaign.json and report.html saying which recordings were labelled and why the
others were left out."""
