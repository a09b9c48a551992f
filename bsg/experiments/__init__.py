"""Experiments: the tables of runs behind the paper's claims, each row a set of content-addressed runs.

Both kinds of table follow one protocol (select rows and seeds, plan keyed runs, complete them, the result, the
records), described in :mod:`bsg.experiments.table`:
table     the protocol and what both tables share: the selection's checks, mean and sample std
records   a table's run records as one ``records.tar.gz``: ``--export`` packs, ``--restore`` unpacks

The navigator's tables (``bsg ablate``):
identity  what names a run: world and store digests, the run key, its ablate.json
plan      the tables' rows and the paper's numbers -> each seed's config and stores (pure)
runs      one run, resumable: navigator, pretraining, the detector rows' stores; the job pool
adopt     ``--adopt``: records of the same experiment on another machine's bytes take the runs' keys
ablation  one table end to end (:func:`bsg.experiments.ablation.run_ablation`)
result    the content of ``<table>.json`` from the scored runs
report    the table's markdown, plot and files; the records to commit
cli       ``bsg ablate``

The detector's variant tables (``bsg det-table``): det_table (variants, runs, extraction over a build), det_table_cli.
"""
