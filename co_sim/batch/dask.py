"""Dask side of batch runs: a worker plugin (kept apart so that workers of the other executors
do not import distributed)."""

from distributed.diagnostics.plugin import WorkerPlugin

from .worker import use_scratch


class ScratchPlugin(WorkerPlugin):
    """Temporary folders of every worker, also of those the nanny restarts, under scratch."""

    name = "co-sim-scratch"

    def __init__(self, scratch: str):
        self.scratch = scratch

    def setup(self, worker) -> None:
        use_scratch(self.scratch)
