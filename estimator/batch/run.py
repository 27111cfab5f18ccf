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
import re
import sys
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..constants import TEXTBOOK_LUMINANCE_RATIO
from ..errors import BatchInputError, EstimatorError, RegionError
from ..io import prefetch
from ..io.atomic import silence_stdout, strict_json
from ..io.decode import OIIO_EXTENSIONS, RAW_EXTENSIONS
from ..measure.regions import load_regions_file
from ..pipeline import measure_photo
from ..report import save_figure, series_figure
from ..scene.model import SceneInputs
from .cluster import check_scheduler, dask_client, run_dask
from .results import ResultsFile, blank_row, optional_module, result_row, sort_rows
from .summary import BatchSummary, combine, parse_flag_list, series_axis, why_not_combined
from .workers import keep_freed_memory, run_local

__all__ = [
    "PHOTO_EXTENSIONS",
    "BatchOptions",
    "BatchSummary",
    "find_photos",
    "keep_freed_memory",
    "measure_many",
    "measure_row",
    "run_batch",
    "sidecar_for",
]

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
    in `exclude` (the results and report files). Each file counts once, however
    many names reach it (symbolic links, a pattern through a link loop): under the
    shortest of its names.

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
    skip = {os.path.realpath(os.fspath(p)) for p in exclude if p}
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
            if os.path.realpath(path) in skip:
                continue
            if os.path.splitext(path)[1].lower() in PHOTO_EXTENSIONS:
                found.add(path)
            else:
                others.add(path)
    found = _once_each(found)
    stems = {os.path.splitext(p)[0] for p in found}
    skipped = [p for p in _once_each(others) if not (p.lower().endswith(".json")
                                                     and os.path.splitext(p)[0] in stems)]
    return sorted(found), len(skipped)


def _once_each(paths):
    """One name per file: the shortest (then first) of the names with one real path."""
    best = {}
    for p in sorted(paths, key=lambda q: (q.count(os.sep), len(q), q)):
        best.setdefault(os.path.realpath(p), p)
    return list(best.values())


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
    return {**blank_row(path, error=batch_message(path, message)), **key}


#: measure's advice, and what batch (which takes no --lit/--shadow/--regions/--auto) says.
_BATCH_ADVICE = ((re.compile(r"give --lit and --shadow(?: rectangles)?(?:, --regions FILE,? or "
                             r"--auto)?"),
                  ("draw the regions in the photo's sidecar (sunangle pick) or give "
                   "--regions-from FILE")),
                 (re.compile(r"--regions FILE"), "--regions-from FILE"),
                 (re.compile(r"(?<![\w-])--auto\b"), "--regions-from auto"))


def batch_message(path, message):
    """A photo's error as a batch row says it: naming the photo (once), with advice in
    batch's options."""
    for pattern, advice in _BATCH_ADVICE:
        message = pattern.sub(advice, message)
    if path not in message:
        message = f"{path}: {message}"
    return message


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


def measure_many(paths, options=None, *, workers=1, scheduler=None, ordered=False,
                 photo_timeout=None, fork=False):
    """Yield one row per photo (see :func:`measure_row`) as the photos finish.

    Parameters
    ----------
    paths : iterable of str
        Photo files (use :func:`find_photos` for folders and patterns).
    options : BatchOptions, optional
    workers : int or None
        1: measure in this process; N > 1: N worker processes (at most one per
        photo and per core); None: the default of :func:`plan_workers` (worker
        processes: a decoder crash or hang costs one error row).
    scheduler : str or distributed.Client, optional
        Address of a Dask distributed scheduler (``tcp://host:port``), or a
        client of one; the photos are measured on its workers instead
        (``sunangle[dask]``).
    ordered : bool
        Yield in the order of `paths` rather than as the photos finish.
    photo_timeout : float, optional
        Worker processes only: a photo not measured within this many seconds
        becomes an error row (default: from its size,
        :func:`estimator.batch.workers.photo_limit_s`).
    fork : bool
        Fork the worker processes (faster to start) instead of ``spawn``: only from
        a process that has not decoded a photo (the ``sunangle batch`` command).

    Examples
    --------
    >>> import pandas as pd                                          # doctest: +SKIP
    >>> rows = measure_many(find_photos(["day/"])[0], BatchOptions(regions="auto"))
    >>> pd.DataFrame(rows)[["path", "solid_angle_sr", "flags"]]      # doctest: +SKIP
    """
    options = options or BatchOptions()
    paths = list(dict.fromkeys(os.path.abspath(os.fspath(p)) for p in paths))  # each once
    if not paths:  # (no worker started for nothing: a resume with every photo done)
        return
    n, in_process, _ = plan_workers(workers, len(paths))
    if scheduler is not None:
        rows = run_dask(paths, options, scheduler, measure_row)
    elif in_process:
        rows = _measure_here(paths, options)
    else:
        rows = run_local(paths, options, n, measure_row, limit=photo_timeout, fork=fork)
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


#: Memory a worker may need with two 24 MP photos in flight (raw, values, tiles). [bytes]
WORKER_MEMORY = 1 << 30


def cores():
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _memory_workers():
    """Workers the available memory holds (WORKER_MEMORY each), or None when unknown.
    Linux's MemAvailable counts the page cache the kernel can drop; free pages do not."""
    try:
        with open("/proc/meminfo") as f:
            kib = next(int(line.split()[1]) for line in f if line.startswith("MemAvailable:"))
        free = kib * 1024
    except (OSError, StopIteration, ValueError, IndexError):
        try:
            free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None
    return max(1, free // WORKER_MEMORY)


def plan_workers(workers, n_photos):
    """(processes, in this process?, note) for a batch of `n_photos`.

    Default (None): one worker process per two cores (each keeps two busy: it
    unpacks the next photo while it measures one), at least one (a crash or a hang
    costs one error row, not the batch), at most one per photo and what the free
    memory holds. ``1``: this process. ``N``: N processes, capped at the photos and
    the cores (more would only queue for them), with a note saying so.
    """
    if workers is not None and workers < 1:
        raise BatchInputError(f"--workers must be at least 1, got {workers}")
    if workers == 1:
        return 1, True, ""
    n_photos, here = max(1, n_photos), cores()
    if workers is None:
        mem = _memory_workers()
        return max(1, min(here // 2, n_photos, mem or n_photos)), False, ""
    n = max(1, min(int(workers), n_photos, here))
    note = ""
    if n < workers:
        why = (f"one per photo ({n_photos})" if n == n_photos else f"one per core ({here} here)")
        note = (f"--workers {workers}: {n} worker process{'es' * (n != 1)} started, {why}; "
                "more would only wait for them")
    return n, False, note


# ------------------------------------------------------------------ sunangle batch
def check_batch_args(results, *, options, workers=None, scheduler=None, resume=False,
                     force=False, report=None, photo_timeout=None):
    """Refuse contradicting or unusable batch options before any work (BatchInputError)."""
    if resume and force:
        raise BatchInputError("--resume continues RESULTS and --force starts it over; give one")
    if scheduler is not None and workers is not None:
        raise BatchInputError("--workers is for local processes; with --scheduler the Dask "
                              "cluster's workers measure the photos; drop one of them")
    if photo_timeout is not None and (scheduler is not None or workers == 1):
        where = "--scheduler's Dask workers" if scheduler is not None else "--workers 1"
        raise BatchInputError(f"--photo-timeout needs local worker processes (a photo stuck in "
                              f"the decoder cannot be stopped inside a process): {where} has "
                              "none; drop one of them")
    if scheduler is not None:
        optional_module("distributed", "dask")
        if isinstance(scheduler, str):
            check_scheduler(scheduler)
    if options.regions not in REGION_SOURCES:
        load_regions_file(options.regions)  # one regions file for all: parsed once, now
    if report is not None and os.path.abspath(report) == os.path.abspath(results):
        raise BatchInputError("--report and RESULTS name the same file")


def run_batch(inputs, results, options=None, *, workers=None, scheduler=None, resume=False,
              force=False, report=None, progress=None, photo_timeout=None, combine_allowed=(),
              fork_workers=False):
    """``sunangle batch``: measure the photos, write RESULTS row by row, then the figure.

    Parameters
    ----------
    inputs : list of str
        Files, folders and glob patterns (:func:`find_photos`).
    results : str
        ``.csv``, ``.jsonl`` or ``.parquet`` (``sunangle[parquet]``).
    options : BatchOptions, optional
    workers, scheduler, photo_timeout
        See :func:`measure_many` (default: :func:`plan_workers`' worker processes).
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
    combine_allowed : iterable of str
        Flags that do not keep a photo out of the combined estimate.
    fork_workers : bool
        Fork the workers (see :func:`measure_many`): for a process that never decoded.

    Returns
    -------
    BatchSummary
        (Ctrl-C propagates as KeyboardInterrupt once the rows so far are safe in
        RESULTS.)
    """
    options = options or BatchOptions()
    check_batch_args(results, options=options, workers=workers, scheduler=scheduler,
                     resume=resume, force=force, report=report, photo_timeout=photo_timeout)
    store = ResultsFile(results, resume=resume, force=force)
    if report is not None:
        store.check_report(report, force or resume)
    photos, n_other = find_photos(inputs, exclude=(results, store.journal, report))
    if not photos:
        raise BatchInputError("no photos among the inputs (looked for "
                              + " ".join(sorted(PHOTO_EXTENSIONS)[:6]) + " ... files)")
    client = dask_client(scheduler) if isinstance(scheduler, str) else scheduler
    run = {"workers": workers, "scheduler": client, "photo_timeout": photo_timeout,
           "fork": fork_workers}
    try:
        rows, new, todo = _write_rows(store, photos, options, run, progress)
    finally:
        if client is not None and client is not scheduler:
            client.close()
    notes = [] if client is not None else [plan_workers(workers, len(todo))[2]]
    combined = combine(rows, combine_allowed)
    notes += _unseen_flags(rows, combine_allowed)
    if report is not None:
        _save_report(rows, combined, report, results)
    failed = tuple((r["path"], r["error"]) for r in rows if r["status"] != "ok")
    ok = [r for r in rows if r["status"] == "ok"]
    return BatchSummary(results=os.fspath(results), n_rows=len(rows), n_ok=len(ok),
                        n_failed=len(failed), n_flagged=sum(bool(r["flags"]) for r in ok),
                        n_measured=len(new), n_resumed=len(photos) - len(todo),
                        n_skipped_files=n_other, combined=combined, failures=failed,
                        report=report, notes=tuple(filter(None, notes)),
                        not_combined="" if combined else why_not_combined(rows, combine_allowed))


def _unseen_flags(rows, allowed):
    seen = {f for r in rows for f in r["flags"].split(";")}
    return [f"--combine-flags-allowed {f}: no photo has this flag (misspelt?)"
            for f in allowed if f not in seen]


def _save_report(rows, combined, report, results):
    """The series figure: photos in the combined estimate filled, the others hollow."""
    fig = series_figure(rows, combined.to_dict() if combined else None,
                        combined.paths if combined else (), series_axis(rows))
    try:
        save_figure(fig, report, force=True)
    except OSError as exc:
        raise BatchInputError(f"{report}: cannot write the report ({exc.strerror or exc}); "
                              f"{results} was written whole") from None


def _write_rows(store, photos, options, run, progress):
    """Measure the photos RESULTS does not hold yet, appending each row as it comes."""
    with store:
        kept = store.start(photos, options)
        todo = [p for p in photos if not store.is_done(p)]
        if progress is not None:
            progress.start(len(todo))
        new = []
        try:
            for row in measure_many(todo, options, **run):
                store.append(row)
                new.append(row)
                if progress is not None:
                    progress.update(row)
        finally:
            if progress is not None:
                progress.close()
        rows = sort_rows(kept + new)
        store.finish(rows)
    return rows, new, todo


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


def _seconds(text):
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not 0.1 <= v <= 86400:
        raise argparse.ArgumentTypeError(f"--photo-timeout must be a number of seconds from 0.1 "
                                         f"to 86400, got {text!r}")
    return v


def _flag_list(text):
    try:
        return parse_flag_list(text)
    except BatchInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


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
                   help="local worker processes, at most one per photo and per core (default: "
                   "one per two cores, at least one: a photo that crashes or hangs the "
                   "decoder costs only its own row); 1 measures in this process (as fast, "
                   "but a decoder crash or hang then stops the batch)")
    p.add_argument("--photo-timeout", type=_seconds, metavar="S",
                   help="a photo not measured within S seconds becomes an error row and its "
                   "worker is replaced (default: 20 s + 1 s per MB of file; not with "
                   "--workers 1 or --scheduler)")
    p.add_argument("--combine-flags-allowed", type=_flag_list, default=(), metavar="FLAG,...",
                   help="flags that do not keep a photo out of the combined estimate (e.g. "
                   "coloured_surface when the surface's colour is known not to bias the "
                   "band); the summary names the photos combined and the flags that kept "
                   "others out")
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
                            report=args.report, progress=progress,
                            photo_timeout=args.photo_timeout,
                            combine_allowed=args.combine_flags_allowed, fork_workers=True)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP (Interrupted): one line
        return _interrupted(args.output, getattr(exc, "signum", None), err)
    text = (strict_json(summary.to_dict()) if args.json else "\n".join(summary.lines())) + "\n"
    try:
        out.write(text)
        out.flush()
    except OSError as exc:
        silence_stdout()  # (the exit's flush must not fail again)
        why = exc.strerror or str(exc)
        raise BatchInputError(f"cannot write the summary to standard output ({why}); "
                              f"{args.output} was written whole") from None
    return summary.exit_code


def _interrupted(results, signum, err):
    """The one stderr line of an interrupted batch, and its exit code."""
    what = f"terminated (signal {signum})" if signum else "interrupted"
    there = [p for p in (results, f"{results}.partial.jsonl") if os.path.exists(p)]
    said = (f"the photos finished so far are in {there[0]}; run the same command with "
            "--resume to measure the rest" if there else "nothing was written")
    if err is not None:
        with contextlib.suppress(OSError, ValueError):
            print(f"sunangle batch: {what}; {said}", file=err, flush=True)
    return 128 + signum if signum else 130
