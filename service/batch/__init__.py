"""Batch jobs: a folder, glob or manifest of panoramas → one Parquet table, a row per input.

``run_batch(BatchConfig(source, out), engine)`` with ``LocalEngine`` (worker processes here) or
``RayEngine`` (Ray Data, the ``ray`` extra); ``read_results(out)`` reads the table back. The
pieces: ``inputs`` (what is read), ``rows`` (the table's columns), ``store`` (committed part
files), ``work`` (one input's computation), ``job`` (the plan and the commits), ``local`` and
``ray_engine`` (the engines). Needs pyarrow (the ``batch`` extra).
"""

from seg2reg.service.batch.job import BatchConfig, BatchReport, run_batch
from seg2reg.service.batch.local import LocalEngine
from seg2reg.service.batch.store import read_results
from seg2reg.service.batch.work import WRITE_SUFFIXES, WorkerSetup
from seg2reg.service.runtime.cpus import available_cpus

__all__ = [
    "WRITE_SUFFIXES",
    "BatchConfig",
    "BatchReport",
    "LocalEngine",
    "WorkerSetup",
    "available_cpus",
    "read_results",
    "run_batch",
]
