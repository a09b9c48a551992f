"""Run machinery shared by the detector and the navigator: config loading, run folder and log, checkpoints with
RNG state, learning-rate schedules, numeric precision, DDP helpers, the resumable sampler, data-loading errors that
stay one line in worker processes, and the training loop.

Nothing here knows a model: :class:`~bsg.runtime.trainer.Trainer` drives any :class:`~bsg.runtime.trainer.Task`.
"""
