"""Experiments: the tables of runs behind the paper's claims (detector and navigator), their identities, plans, runs
and reports."""
