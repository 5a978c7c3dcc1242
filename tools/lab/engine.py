"""Campaign runs on Dask distributed: a local cluster by default, any running cluster by address.

Each run is one ``dotpaint run`` (four processes) executed by a worker as a
subprocess; a worker runs one at a time per thread, on a vehicle instance
its host allocates (:mod:`tools.lab.instances`), so two runs on one host never
share a port while two hosts may use the same numbers.  A run's folder is
made complete or not at all: it is written in a temporary folder and then
moved into ``--out`` (local cluster, or ``--shared-out``: the workers see the
folder) or sent back as a compressed archive that the campaign unpacks.  A
worker that dies loses only the runs it was running: the scheduler gives
them to another worker (Dask's ``allowed-failures``), and its runs'
processes stop with it.
"""
from __future__ import annotations

import contextlib
import io
import os
import shutil
import socket
import subprocess
import sys
import tarfile
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from dotpaint.lifecycle import die_with_parent
from tools.lab.instances import allocate_instance

INSTANCES_PER_HOST = 200  # instances tried per host, from --first-instance


@dataclass(frozen=True)
class RunSpec:
    """One run: its folder name, its ``dotpaint run`` arguments (without instance and output),
    the input files it names (option -> (file name, content), shipped to remote workers) and
    what the campaign wants back with the result."""

    name: str
    argv: tuple[str, ...]
    inputs: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)


@dataclass
class RunOutcome:
    name: str
    exit: int
    host: str
    wall_s: float
    archive: bytes | None = None  # the run folder as .tar.gz, when the campaign cannot see the worker's disk
    error: str = ""


@dataclass(frozen=True)
class EngineOptions:
    scheduler: str | None = None  # a running cluster; None: a local one of ``workers`` processes
    workers: int = os.cpu_count() or 1
    shared_out: bool = False  # the workers of a remote cluster see --out too
    first_instance: int = 30


def execute(spec: RunSpec, out: str | None, first_instance: int) -> RunOutcome:
    """On a worker: run ``spec`` and deliver its folder into ``out`` (seen by this host) or, when
    ``out`` is None, as an archive in the outcome."""
    start = time.monotonic()
    staging_parent = Path(out) if out is not None else None
    if staging_parent is not None:
        staging_parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{spec.name}.partial-", dir=staging_parent) as staging:
        folder = Path(staging) / spec.name
        argv = list(spec.argv)
        for option, (filename, content) in spec.inputs.items():
            path = Path(staging) / filename
            path.write_bytes(content)
            argv[argv.index(option) + 1] = str(path)
        with allocate_instance(first_instance, INSTANCES_PER_HOST) as instance:
            proc = subprocess.run([sys.executable, "-m", "tools.run", *argv, "--instance", str(instance),
                                   "--out", str(folder), "--quiet"], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True, preexec_fn=die_with_parent)
        outcome = RunOutcome(spec.name, proc.returncode, socket.gethostname(), time.monotonic() - start,
                             error=proc.stderr.strip()[-500:])
        if not folder.exists():
            return outcome
        if out is None:
            buffer = io.BytesIO()
            with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
                tar.add(folder, arcname=spec.name)
            outcome.archive = buffer.getvalue()
        else:
            _replace(folder, Path(out) / spec.name)
    return outcome


def _replace(source: Path, target: Path) -> None:
    """Put a finished run folder where an older one of the same name may be."""
    if target.exists():
        old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
        target.rename(old)
        source.rename(target)
        shutil.rmtree(old)
    else:
        source.rename(target)


def unpack(outcome: RunOutcome, out: Path) -> None:
    """A run folder sent back as an archive, into ``out`` (complete or not at all)."""
    if outcome.archive is None:
        return
    with tempfile.TemporaryDirectory(prefix=f".{outcome.name}.partial-", dir=out) as staging:
        with tarfile.open(fileobj=io.BytesIO(outcome.archive), mode="r:gz") as tar:
            tar.extractall(staging, filter="data")
        _replace(Path(staging) / outcome.name, out / outcome.name)
    outcome.archive = None


def clean_partial(out: Path) -> None:
    """Remove what an interrupted campaign left half-written in ``out``."""
    for path in out.glob(".*.partial-*"):
        shutil.rmtree(path, ignore_errors=True)
    for path in out.glob(".*.old-*"):
        shutil.rmtree(path, ignore_errors=True)


@contextlib.contextmanager
def connect(options: EngineOptions) -> Iterator["distributed.Client"]:  # noqa: F821 (imported below)
    """A client of the cluster at ``options.scheduler``, or of a new local one (one thread per
    worker process: a worker runs one campaign run at a time)."""
    from dask.distributed import Client, LocalCluster

    if options.scheduler:
        with Client(options.scheduler) as client:
            yield client
        return
    with LocalCluster(n_workers=options.workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      scheduler_port=0) as cluster, Client(cluster) as client:
        yield client


def run_all(specs: list[RunSpec], out: Path, options: EngineOptions,
            on_outcome: Callable[[RunSpec, RunOutcome, dict], None]) -> None:
    """Submit every run; call ``on_outcome(spec, outcome, progress)`` as each ends, in completion
    order, with progress = done / running / failed / total / elapsed_s / eta_s."""
    from dask.distributed import as_completed

    out.mkdir(parents=True, exist_ok=True)
    clean_partial(out)
    delivered_out = str(out.resolve()) if options.shared_out or not options.scheduler else None
    start = time.monotonic()
    with connect(options) as client:
        futures = {client.submit(execute, spec, delivered_out, options.first_instance, pure=False,
                                 key=f"dotpaint-run-{spec.name}-{uuid.uuid4().hex[:8]}"): spec for spec in specs}
        done = failed = 0
        for future in as_completed(futures):
            spec = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # the run could not be executed (e.g. its workers kept dying)
                outcome = RunOutcome(spec.name, -1, "", 0.0, error=f"{type(exc).__name__}: {exc}")
            unpack(outcome, out)
            done += 1
            failed += outcome.exit != 0
            elapsed_s = time.monotonic() - start
            threads = client.nthreads()  # a worker may hold more tasks than it runs at once
            running = sum(min(len(keys), threads.get(worker, 1)) for worker, keys in client.processing().items())
            on_outcome(spec, outcome, {"done": done, "running": running, "failed": failed, "total": len(specs),
                                       "elapsed_s": elapsed_s,
                                       "eta_s": elapsed_s / done * (len(specs) - done)})
    clean_partial(out)  # what the runs of a worker that died had begun
