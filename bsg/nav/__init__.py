"""Vision-language navigation over Matterport3DSimulator connectivity graphs: data, environment, metrics, baselines.

Modules: ``graph`` (one scan's nav graph with cached shortest paths), ``world`` (a ``--data`` folder),
``data`` (R2R / REVERIE / R4R episodes), ``env`` (the batched environment), ``features`` (the feature-store
protocol), ``tokenizer`` (WordPiece), ``metrics`` (pure metric functions), ``submission`` (the official
submission format), ``evaluate`` / ``baselines`` / ``r4r`` / ``render`` (the ``bsg`` commands), ``toy``
(tiny worlds for tests and benchmarks).
"""
