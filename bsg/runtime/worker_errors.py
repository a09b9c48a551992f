"""Input errors that stay one line when a ``DataLoader`` worker process raises them.

A worker's exception reaches the main process through ``torch.utils.data``'s ``ExceptionWrapper``, which keeps
only its type and its formatted traceback and re-raises ``type(text)`` (a ``RuntimeError`` when that cannot be
built, as for :class:`~m3d2.errors.FormatError`). :func:`one_line_errors` turns a ``FormatError`` or ``InputError``
raised inside a worker into a :class:`WorkerInputError`, which rebuilds itself from that text with the original
one-line message, so the command line still prints one line and exits 2 (:mod:`m3d2.commands`).
:func:`loader_batches` iterates a loader and stops its workers as soon as an error ends the iteration.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator

from torch.utils.data import DataLoader, get_worker_info

from m3d2.errors import FormatError, InputError


class WorkerInputError(InputError):
    """A ``FormatError`` or ``InputError`` of a ``DataLoader`` worker; ``str()`` is the original one-line message.

    Built in the worker from that message, and in the main process from ``ExceptionWrapper``'s text, which ends
    with ``<module>.WorkerInputError: <message>``: the part after the last such prefix is kept.
    """

    def __init__(self, message: str):
        prefix = f"{type(self).__module__}.{type(self).__qualname__}: "
        _, found, tail = message.rpartition(prefix)
        super().__init__(tail.rstrip("\n") if found else message)


def one_line_errors(getitem):
    """Decorate a ``Dataset.__getitem__``: inside a ``DataLoader`` worker, its ``FormatError`` / ``InputError``
    becomes a :class:`WorkerInputError` with the same message; in the main process (``num_workers=0``) it is
    raised unchanged."""

    @functools.wraps(getitem)
    def wrapper(self, i):
        try:
            return getitem(self, i)
        except (FormatError, InputError) as e:
            if get_worker_info() is None or isinstance(e, WorkerInputError):
                raise
            raise WorkerInputError(str(e)) from None

    return wrapper


def loader_batches(loader: DataLoader) -> Iterator:
    """The batches of ``loader``; when an error (or closing this generator) ends the iteration, the worker processes
    are shut down at once. torch leaves a failed iterator to the garbage collector, whose shutdown waits 5 s for
    each worker; ``_shutdown_workers`` is the iterator's own clean exit (it has no public one)."""
    batches = iter(loader)
    try:
        yield from batches
    except BaseException:
        shutdown = getattr(batches, "_shutdown_workers", None)  # absent with num_workers=0
        if shutdown is not None:
            shutdown()
        raise
