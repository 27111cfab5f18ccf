"""Many photos: one row per photo, measured in worker processes or on a Dask cluster.

- :func:`find_photos` turns files, folders (recursive) and glob patterns into a
  sorted list of the files :func:`estimator.io.decode.load_linear` reads.
- :func:`measure_row` measures one photo into one flat row (the scalars of
  ``measure --json``); a photo that fails becomes an ``error`` row with the
  one-line message ``measure`` would print, so one bad file never stops a batch.
- :func:`measure_many` yields the rows of many photos as they finish: in this
  process (``workers=1``), in ``spawn``-started worker processes that keep
  their imports (LibRaw handles do not survive ``fork``; a worker that dies,
  e.g. in the decoder, costs one error row and is replaced), or on an existing
  Dask cluster (``scheduler="tcp://host:port"``, the ``sunangle[dask]`` extra;
  the workers must see the same paths).
- :func:`run_batch` is ``sunangle batch``: rows go to RESULTS as each photo
  finishes (see :mod:`estimator.batch.results` for the files, the resume rule
  and the combined estimate), then the series figure.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import os
import sys
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..constants import TEXTBOOK_LUMINANCE_RATIO
from ..errors import BatchInputError, EstimatorError, RegionError
from ..io import prefetch
from ..io.atomic import strict_json
from ..io.decode import OIIO_EXTENSIONS, RAW_EXTENSIONS
from ..measure.regions import load_regions_file
from ..pipeline import measure_photo
from ..report import save_figure, series_figure
from ..scene.model import SceneInputs
from .results import (
    BatchSummary,
    ResultsFile,
    blank_row,
    combine,
    optional_module,
    result_row,
    series_axis,
    sort_rows,
)
from .workers import keep_freed_memory, run_local

__all__ = ["BatchOptions", "BatchSummary", "PHOTO_EXTENSIONS", "find_photos", "measure_row",
           "measure_many", "run_batch", "sidecar_for", "keep_freed_memory"]

#: What a folder or pattern contributes: the extensions load_linear reads.
PHOTO_EXTENSIONS = frozenset(RAW_EXTENSIONS | OIIO_EXTENSIONS)
#: Ways to find a photo's regions besides one regions FILE for all.
REGION_SOURCES = ("sidecar", "auto")


# ------------------------------------------------------------------ inputs
def find_photos(inputs, exclude=()):
    """Sorted absolute paths of the photos named by files, folders and glob patterns.

    Folders are searched recursively and patterns expanded (``**`` included);
    only files with an extension in :data:`PHOTO_EXTENSIONS` count, hidden files
    (a name starting with a dot) in folders are skipped, and so are the paths
    in `exclude` (the results and report files).

    Returns
    -------
    (list of str, int)
        The photos and the number of other files skipped (not counting the
        photos' ``.json`` sidecars).

    Raises
    ------
    BatchInputError
        An input that is neither a file, a folder nor a pattern that matches.
    """
    skip = {os.path.abspath(os.fspath(p)) for p in exclude if p}
    found, others = set(), set()
    for item in inputs:
        item = os.fspath(item)
        if os.path.isdir(item):
            candidates = _walk(item)
        elif os.path.exists(item):
            candidates = [item]
        elif glob.has_magic(item):
            candidates = []
            for hit in sorted(glob.glob(item, recursive=True)):
                candidates += _walk(hit) if os.path.isdir(hit) else [hit]
            if not candidates:
                raise BatchInputError(f"{item}: no file matches this pattern")
        else:
            raise BatchInputError(f"{item}: no such file or folder")
        for path in candidates:
            path = os.path.abspath(path)
            if path in skip:
                continue
            if os.path.splitext(path)[1].lower() in PHOTO_EXTENSIONS:
                found.add(path)
            else:
                others.add(path)
    stems = {os.path.splitext(p)[0] for p in found}
    skipped = [p for p in others if not (p.lower().endswith(".json")
                                         and os.path.splitext(p)[0] in stems)]
    return sorted(found), len(skipped)


def _walk(folder):
    out = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        out += [os.path.join(root, f) for f in sorted(files) if not f.startswith(".")]
    return out


def sidecar_for(path):
    """The regions file that goes with a photo: the same stem with ``.json``."""
    return os.path.splitext(os.fspath(path))[0] + ".json"


# ------------------------------------------------------------------ one photo
@dataclass(frozen=True)
class BatchOptions:
    """How every photo of a batch is measured (the ``measure`` options, picklable).

    Attributes
    ----------
    regions : str
        ``sidecar`` (each photo's same-stem ``.json``, a synthetic sidecar
        counts), ``auto``, or one regions file for all photos.
    method, mode, band, luminance_ratio, luminance_ratio_ci, scene, assume_linear, assume_srgb,
    vignetting, flat, penumbra
        As for :func:`estimator.pipeline.measure_photo` (one flat frame for all photos).
    """

    regions: str = "sidecar"
    method: str = "mean"
    mode: str | None = None
    band: str = "luminance"
    luminance_ratio: float = TEXTBOOK_LUMINANCE_RATIO
    luminance_ratio_ci: tuple | None = None
    scene: SceneInputs = field(default_factory=SceneInputs)
    assume_linear: bool = False
    assume_srgb: bool = False
    vignetting: str = "none"
    flat: str | None = None
    penumbra: dict | None = None

    def measure_kwargs(self, path):
        """Keyword arguments of :func:`measure_photo` for one photo."""
        kw = dict(method=self.method, mode=self.mode, band=self.band,
                  luminance_ratio=self.luminance_ratio,
                  luminance_ratio_ci=self.luminance_ratio_ci, scene=self.scene,
                  assume_linear=self.assume_linear, assume_srgb=self.assume_srgb)
        if self.vignetting != "none":  # only then: measure_photo without it stays callable
            kw.update(vignetting=self.vignetting, flat=self.flat)
        if self.penumbra:
            kw["penumbra"] = dict(self.penumbra)
        if self.regions == "auto":
            kw["auto"] = True
        elif self.regions == "sidecar":
            side = sidecar_for(path)
            if not os.path.exists(side):
                raise RegionError(f"{path}: no regions file {os.path.basename(side)} beside the "
                                  "photo; write one, or give --regions-from FILE or auto")
            kw["regions_file"] = side
        else:
            kw["regions_file"] = self.regions
        return kw


def measure_row(path, options=None):
    """Measure one photo into one row; never raises for a bad photo (an ``error`` row).

    Parameters
    ----------
    path : str
    options : BatchOptions, optional

    Returns
    -------
    dict
        The columns of :data:`estimator.batch.results.COLUMNS`: ``path``, ``size``
        and ``mtime_ns`` (the resume key), ``status`` (``ok``/``error``),
        ``error`` (the message), and the scalars of ``measure --json``.
    """
    options = options or BatchOptions()
    path = os.path.abspath(os.fspath(path))
    try:
        st = os.stat(path)
        key = dict(path=path, size=st.st_size, mtime_ns=st.st_mtime_ns)
    except OSError as exc:
        return blank_row(path, error=f"{path}: {exc.strerror or exc}")
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            res = measure_photo(path, **options.measure_kwargs(path))
        return {**result_row(res), **key}
    except EstimatorError as exc:
        message = str(exc)
    except MemoryError:
        message = f"{path}: not enough memory for this photo"
    except OSError as exc:
        message = f"{exc.filename or path}: {exc.strerror or exc}"
    except Exception as exc:  # noqa: BLE001 - a bug must not stop the batch; the row says so
        message = f"{path}: internal error: {type(exc).__name__}: {exc} (a bug: please report it)"
    return {**blank_row(path, error=message), **key}


# ------------------------------------------------------------------ many photos
def _measure_here(paths, options):
    """measure_row of each path in this process, the next photo's LibRaw unpack running
    in a thread meanwhile (:mod:`estimator.io.prefetch`: the GIL is released in it)."""
    try:
        for i, path in enumerate(paths):
            if i + 1 < len(paths):
                prefetch.start(paths[i + 1])
            row = measure_row(path, options)
            prefetch.discard(path)  # a photo that failed before its decode: let the unpack go
            yield row
    finally:  # stopped early (Ctrl-C, a closed generator): no handle left behind
        for path in paths:
            prefetch.discard(path)


def measure_many(paths, options=None, *, workers=1, scheduler=None, ordered=False):
    """Yield one row per photo (see :func:`measure_row`) as the photos finish.

    Parameters
    ----------
    paths : iterable of str
        Photo files (use :func:`find_photos` for folders and patterns).
    options : BatchOptions, optional
    workers : int or None
        1: measure in this process; N > 1: N worker processes started with
        ``spawn`` (at most one per photo); None: one per core.
    scheduler : str or distributed.Client, optional
        Address of a Dask distributed scheduler (``tcp://host:port``), or a
        client of one; the photos are measured on its workers instead
        (``sunangle[dask]``).
    ordered : bool
        Yield in the order of `paths` rather than as the photos finish.

    Examples
    --------
    >>> import pandas as pd                                          # doctest: +SKIP
    >>> rows = measure_many(find_photos(["day/"])[0], BatchOptions(regions="auto"))
    >>> pd.DataFrame(rows)[["path", "solid_angle_sr", "flags"]]      # doctest: +SKIP
    """
    options = options or BatchOptions()
    paths = list(dict.fromkeys(os.path.abspath(os.fspath(p)) for p in paths))  # each once
    workers = _worker_count(workers, len(paths))
    if scheduler is not None:
        rows = _run_dask(paths, options, scheduler)
    elif workers <= 1:
        rows = _measure_here(paths, options)
    else:
        rows = run_local(paths, options, workers, measure_row)
    with contextlib.closing(rows):
        if not ordered:
            yield from rows
            return
        waiting, nxt = {}, 0
        for row in rows:
            waiting[row["path"]] = row
            while nxt < len(paths) and paths[nxt] in waiting:
                yield waiting.pop(paths[nxt])
                nxt += 1


def _worker_count(workers, n_photos):
    # default: one per core, even where one process would be as fast (two cores: it keeps
    # both busy, docs/batch.md): a worker process is what makes a decoder crash one error row
    if workers is None:
        try:
            workers = len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            workers = os.cpu_count() or 1
    if workers < 1:
        raise BatchInputError(f"--workers must be at least 1, got {workers}")
    return max(1, min(int(workers), n_photos))


def dask_client(address, timeout="10s"):
    """A ``distributed.Client`` of the scheduler at `address` (BatchInputError if none)."""
    distributed = optional_module("distributed", "dask")
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise BatchInputError(f"cannot reach the Dask scheduler at {address} ({exc}); start "
                              "one (dask scheduler, dask worker) or drop --scheduler") from None


def _run_dask(paths, options, scheduler):
    """Rows computed on a Dask distributed cluster, streamed back as they finish."""
    distributed = optional_module("distributed", "dask")
    own = isinstance(scheduler, str)
    client = dask_client(scheduler) if own else scheduler
    futures = {}
    try:
        with client.as_current():  # the futures find their client without a global default
            batch = client.map(measure_row, paths, options=options, pure=False)
            futures = dict(zip(batch, paths))
            for fut in distributed.as_completed(batch):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - the cluster lost it: an error row
                    row = blank_row(futures[fut], error=f"{futures[fut]}: the Dask task failed "
                                    f"({type(exc).__name__}: {exc})")
                fut.release()
                yield row
    finally:
        with contextlib.suppress(Exception):
            client.cancel([f for f in futures if not f.done()])
        if own:
            client.close()


# ------------------------------------------------------------------ sunangle batch
def check_batch_args(results, *, options, workers=None, scheduler=None, resume=False,
                     force=False, report=None):
    """Refuse contradicting or unusable batch options before any work (BatchInputError)."""
    if resume and force:
        raise BatchInputError("--resume continues RESULTS and --force starts it over; give one")
    if scheduler is not None and workers is not None:
        raise BatchInputError("--workers is for local processes; with --scheduler the Dask "
                              "cluster's workers measure the photos; drop one of them")
    if scheduler is not None:
        optional_module("distributed", "dask")
    if options.regions not in REGION_SOURCES:
        load_regions_file(options.regions)  # one regions file for all: parsed once, now
    if report is not None and os.path.abspath(report) == os.path.abspath(results):
        raise BatchInputError("--report and RESULTS name the same file")


def run_batch(inputs, results, options=None, *, workers=None, scheduler=None, resume=False,
              force=False, report=None, progress=None):
    """``sunangle batch``: measure the photos, write RESULTS row by row, then the figure.

    Parameters
    ----------
    inputs : list of str
        Files, folders and glob patterns (:func:`find_photos`).
    results : str
        ``.csv``, ``.jsonl`` or ``.parquet`` (``sunangle[parquet]``).
    options : BatchOptions, optional
    workers, scheduler
        See :func:`measure_many` (default: one worker per core).
    resume : bool
        Continue an existing RESULTS: photos with an ``ok`` row of the same
        path, size and mtime are skipped; error rows and rows of changed
        files are measured again.
    force : bool
        Start RESULTS over (and replace the report).
    report : str, optional
        Series figure (png, pdf, svg): solid angle and ratio per photo and the
        combined estimate.
    progress : object, optional
        Called as ``progress.start(total)``, ``progress.update(row)`` for each
        new row and ``progress.close()``.

    Returns
    -------
    BatchSummary
        (Ctrl-C propagates as KeyboardInterrupt once the rows so far are safe in
        RESULTS.)
    """
    options = options or BatchOptions()
    check_batch_args(results, options=options, workers=workers, scheduler=scheduler,
                     resume=resume, force=force, report=report)
    store = ResultsFile(results, resume=resume, force=force)
    if report is not None:
        store.check_report(report, force or resume)
    photos, n_other = find_photos(inputs, exclude=(results, store.journal, report))
    if not photos:
        raise BatchInputError("no photos among the inputs (looked for "
                              + " ".join(sorted(PHOTO_EXTENSIONS)[:6]) + " ... files)")
    client = dask_client(scheduler) if isinstance(scheduler, str) else scheduler
    try:
        rows, new, n_todo = _write_rows(store, photos, options, workers, client, progress)
    finally:
        if client is not None and client is not scheduler:
            client.close()
    combined = combine(rows)
    if report is not None:
        fig = series_figure(rows, combined.to_dict() if combined else None,
                            combined.paths if combined else (), series_axis(rows))
        save_figure(fig, report, force=True)
    failed = tuple((r["path"], r["error"]) for r in rows if r["status"] != "ok")
    ok = [r for r in rows if r["status"] == "ok"]
    return BatchSummary(results=os.fspath(results), n_rows=len(rows), n_ok=len(ok),
                        n_failed=len(failed), n_flagged=sum(bool(r["flags"]) for r in ok),
                        n_measured=len(new), n_resumed=len(photos) - n_todo,
                        n_skipped_files=n_other, combined=combined, failures=failed,
                        report=report)


def _write_rows(store, photos, options, workers, scheduler, progress):
    """Measure the photos RESULTS does not hold yet, appending each row as it comes."""
    with store:
        kept = store.start(photos, options)
        todo = [p for p in photos if not store.is_done(p)]
        if progress is not None:
            progress.start(len(todo))
        new = []
        try:
            for row in measure_many(todo, options, workers=workers, scheduler=scheduler):
                store.append(row)
                new.append(row)
                if progress is not None:
                    progress.update(row)
        finally:
            if progress is not None:
                progress.close()
        rows = sort_rows(kept + new)
        store.finish(rows)
    return rows, new, len(todo)


class TqdmProgress:
    """A tqdm bar on `stream` (a terminal's stderr): photos done, failures, time left.

    tqdm is imported on first use (48 ms to import: not for every command); if it
    is missing there is no bar, and the batch runs all the same.
    """

    def __init__(self, stream):
        self.stream, self.bar, self.failed = stream, None, 0

    def start(self, total):
        try:
            tqdm = optional_module("tqdm", None)
        except EstimatorError:
            return
        self.bar = tqdm.tqdm(total=total, unit="photo", file=self.stream, dynamic_ncols=True,
                             leave=False)

    def update(self, row):
        if self.bar is None:
            return
        self.failed += row["status"] != "ok"
        self.bar.set_postfix_str(f"{self.failed} failed", refresh=False)
        self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


# ------------------------------------------------------------------ command line
def _workers(text):
    if not text.strip().isdigit() or not 1 <= int(text) <= 4096:
        raise argparse.ArgumentTypeError(f"--workers must be a whole number from 1 to 4096, "
                                         f"got {text!r}")
    return int(text)


def add_arguments(p):
    """The batch-only options of ``sunangle batch`` (the measure options are cli's).

    They live here, not in :mod:`estimator.cli.command`, only because that module is at
    the project's 650-line limit.
    """
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="photo files, folders (searched recursively) or quoted glob patterns; "
                   "processed in sorted order")
    p.add_argument("-o", "--output", required=True, metavar="RESULTS",
                   help="results file: .csv, .jsonl or .parquet (sunangle[parquet]); one row "
                   "per photo, written as each finishes")
    p.add_argument("--regions-from", default="sidecar", metavar="sidecar|auto|FILE",
                   help="regions of each photo: its same-stem .json (default; a synth sidecar "
                   "counts), auto, or one regions FILE for all photos (a fixed camera)")
    p.add_argument("--workers", type=_workers, metavar="N",
                   help="local worker processes (default: one per core; 1 measures in this "
                   "process: on 2 cores as fast, but a decoder crash then stops the batch)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="measure on an existing Dask cluster, e.g. tcp://host:8786 "
                   "(sunangle[dask]; its workers must see the same paths)")
    p.add_argument("--resume", action="store_true",
                   help="continue RESULTS: skip photos with an ok row of the same size and "
                   "mtime, measure the rest (error rows are retried)")
    p.add_argument("--force", action="store_true",
                   help="start RESULTS over and replace the report")
    p.add_argument("--report", metavar="FILE",
                   help="series figure (png, pdf, svg): solid angle and ratio per photo, the "
                   "combined estimate")
    return p


def cmd_batch(args, out, scene):
    """``sunangle batch`` once cli has checked the measure options; returns the exit code."""
    options = BatchOptions(regions=args.regions_from, method=args.method, mode=args.mode,
                           band=args.band, luminance_ratio=args.luminance_ratio,
                           luminance_ratio_ci=args.luminance_ratio_ci, scene=scene,
                           assume_linear=args.assume_linear, assume_srgb=args.assume_srgb,
                           vignetting=getattr(args, "vignetting", "none"),
                           flat=getattr(args, "flat", None),
                           penumbra=getattr(args, "penumbra", None))
    keep_freed_memory()
    err = sys.stderr
    progress = TqdmProgress(err) if err is not None and err.isatty() else None
    try:
        summary = run_batch(args.inputs, args.output, options, workers=args.workers,
                            scheduler=args.scheduler, resume=args.resume, force=args.force,
                            report=args.report, progress=progress)
    except KeyboardInterrupt:
        if os.path.exists(args.output) and err is not None:
            print(f"sunangle batch: the photos finished so far are in {args.output}; run the "
                  "same command with --resume to measure the rest", file=err, flush=True)
        raise
    if args.json:
        print(strict_json(summary.to_dict()), file=out)
    else:
        print("\n".join(summary.lines()), file=out)
    return summary.exit_code
