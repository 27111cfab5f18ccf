"""A batch's results: the row of a photo, the RESULTS file, and the combined estimate.

RESULTS files (``.csv``, ``.jsonl`` or ``.parquet``) hold one row per photo with
the columns of :data:`COLUMNS`, in the same types in every format (a missing
number is empty/null, a missing text is the empty string).

- Rows are appended as each photo finishes, each flushed and ``fsync``-ed, so
  a crash or Ctrl-C loses at most the photos in flight; a row cut short by a
  crash is dropped when the file is read again. Parquet cannot be appended
  to: its rows go to ``RESULTS.partial.jsonl`` and become the Parquet file
  when the run ends (also after Ctrl-C); a run that was killed leaves the
  journal, which ``--resume`` reads.
- A new RESULTS is created exclusively; an existing one needs ``resume``
  (continue) or ``force`` (start over); one run at a time writes it (a lock).
- ``resume`` keeps the ``ok`` rows whose photo has the same path, size and
  mtime, and measures the rest again (error rows are retried, changed files
  redone); rows of photos not among the inputs are kept.
- A finished run rewrites RESULTS sorted by path (atomically), so the file
  does not depend on the order the workers finished in, nor on interruptions.

The combined estimate and the summary are :mod:`estimator.batch.summary`'s.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import importlib
import io
import json
import math
import os
import tempfile
import weakref

try:
    import fcntl
except ImportError:  # not POSIX: RESULTS is then not locked against a second run
    fcntl = None

from ..errors import EstimatorError, OutputExistsError
from ..io.atomic import check_output

__all__ = [
    "COLUMNS",
    "RESULT_FORMATS",
    "ResultsFile",
    "blank_row",
    "optional_module",
    "read_results",
    "result_row",
    "sort_rows",
]

RESULT_FORMATS = (".csv", ".jsonl", ".parquet")

_S, _I, _F, _B = str, int, float, bool
#: (name, type) of every column, in file order.
COLUMNS = (
    ("path", _S), ("size", _I), ("mtime_ns", _I), ("status", _S), ("error", _S),
    ("ratio", _F), ("ratio_ci_lo", _F), ("ratio_ci_hi", _F),
    ("solid_angle_sr", _F), ("solid_angle_ci_sr_lo", _F), ("solid_angle_ci_sr_hi", _F),
    ("angular_diameter_deg", _F), ("angular_diameter_ci_deg_lo", _F),
    ("angular_diameter_ci_deg_hi", _F), ("relative_to_sun", _F),
    ("method", _S), ("band", _S), ("band_source", _S), ("band_systematic", _F),
    ("confidence", _F), ("flags", _S),
    ("model", _S), ("model_reason", _S), ("sun_incidence_deg", _F),
    ("sun_incidence_source", _S), ("sky_view_lit", _F), ("sky_view_shadow", _F),
    ("luminance_ratio", _F), ("luminance_ratio_ci_lo", _F), ("luminance_ratio_ci_hi", _F),
    ("capture_time", _S), ("utc_offset", _S), ("exposure_time_s", _F), ("f_number", _F),
    ("iso", _F), ("gps_latitude_deg", _F), ("gps_longitude_deg", _F), ("gps_altitude_m", _F),
    ("camera_make", _S), ("camera_model", _S),
    ("source_format", _S), ("mode", _S), ("known_linear", _B), ("region_source", _S),
    ("vignetting", _S),
    ("n_lit", _I), ("n_shadow", _I), ("n_lit_saturated", _I), ("n_shadow_saturated", _I),
    ("n_tiles", _I), ("shadow_snr", _F), ("lit_level", _F), ("shadow_level", _F),
    ("image_model", _S), ("image_model_delta_bic", _F), ("log_ratio_se_statistical", _F),
    ("ratio_ci_statistical_lo", _F), ("ratio_ci_statistical_hi", _F),
    ("geometric_solid_angle_sr", _F), ("geometric_solid_angle_ci_sr_lo", _F),
    ("geometric_solid_angle_ci_sr_hi", _F), ("geometric_angular_diameter_deg", _F),
    ("penumbra_width_px", _F), ("penumbra_blur_px", _F), ("implied_luminance_ratio", _F),
    ("implied_luminance_ratio_ci_lo", _F), ("implied_luminance_ratio_ci_hi", _F),
    ("truth_ratio", _F), ("truth_solid_angle_sr", _F),
)
NAMES = tuple(n for n, _ in COLUMNS)
_TYPES = dict(COLUMNS)
#: measure --json intervals, split into <name>_lo and <name>_hi.
_INTERVALS = ("ratio_ci", "solid_angle_ci_sr", "angular_diameter_ci_deg", "luminance_ratio_ci",
              "ratio_ci_statistical", "geometric_solid_angle_ci_sr", "implied_luminance_ratio_ci")
_METADATA = {"capture_time": "capture_time", "utc_offset": "utc_offset",
             "exposure_time_s": "exposure_time_s", "f_number": "f_number", "iso": "iso",
             "gps_latitude_deg": "gps_latitude_deg", "gps_longitude_deg": "gps_longitude_deg",
             "gps_altitude_m": "gps_altitude_m", "camera_make": "make", "camera_model": "model"}


def optional_module(name, extra):
    """Import an optional library on first use; missing, it is a one-line error naming the
    extra to install (these libraries are heavy or optional, so never imported up front)."""
    try:
        return importlib.import_module(name)
    except ImportError:
        what = f"'sunangle[{extra}]'" if extra else name.split(".")[0]
        raise EstimatorError(f"this needs {name.split('.')[0]}: pip install {what}") from None


# ------------------------------------------------------------------ rows
def _coerce(kind, v):
    if kind is _S:
        return "" if v is None else str(v)
    if v is None or v == "":
        return None
    if kind is _F:
        v = float(v)
        return v if math.isfinite(v) else None
    if kind is _B:
        if isinstance(v, str):
            return {"true": True, "false": False}[v]
        return bool(v)
    if isinstance(v, float) and not v.is_integer():
        raise ValueError(f"not a whole number: {v}")
    return int(v)


def _finite(v):
    """A finite float, or None (a sidecar's truth may hold anything: text, a 400-digit int)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        v = float(v)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


def normalize(row):
    """A row with every column, in column order and type (see the module docstring)."""
    return {n: _coerce(t, row.get(n)) for n, t in COLUMNS}


def blank_row(path, error="", status="error"):
    """A row without measurement: an error, or the key of a photo alone."""
    return normalize({"path": path, "status": status, "error": " ".join(str(error).split())})


def result_row(res):
    """The row of a :class:`estimator.pipeline.PhotoResult` (path, size, mtime left to add)."""
    d = res.to_dict()
    row = {k: v for k, v in d.items() if k in _TYPES}
    for k in _INTERVALS:
        row[f"{k}_lo"], row[f"{k}_hi"] = d.get(k) or (None, None)
    md = d.get("metadata") or {}
    row.update({col: md.get(key) for col, key in _METADATA.items()})
    row["flags"] = ";".join(dict.fromkeys(d["flags"]))
    row["sun_incidence_source"] = res.estimate.model.incidence_source
    truth = d.get("truth") or {}
    row["truth_ratio"], row["truth_solid_angle_sr"] = (_finite(truth.get(k))
                                                       for k in ("ratio", "solid_angle_sr"))
    row.update(path=os.path.abspath(d["file"]), status="ok", error="")
    return normalize(row)


def sort_rows(rows):
    """One row per path (the last one), sorted by path."""
    last = {r["path"]: r for r in rows}
    return [last[p] for p in sorted(last)]


# ------------------------------------------------------------------ formats
def _csv_line(row):
    buf = io.StringIO()
    cells = []
    for n, t in COLUMNS:
        v = row[n]
        cells.append("" if v is None else ("true" if v else "false") if t is _B
                     else repr(v) if t is _F else str(v))
    csv.writer(buf, lineterminator="\n").writerow(cells)
    return buf.getvalue()


def _json_line(row):
    return json.dumps(row, allow_nan=False, ensure_ascii=False) + "\n"


def _complete_text(data, path):
    """The text of a stream file without a last line cut short by a crash; (text, was_cut)."""
    cut = not data.endswith(b"\n") and len(data) > 0
    if cut:
        data = data[: data.rfind(b"\n") + 1]
    try:
        return data.decode("utf-8"), cut
    except UnicodeDecodeError:
        raise EstimatorError(f"{path}: is not a results file (not UTF-8 text)") from None


def _csv_records(text):
    """csv.reader's records without its 128 kB field limit (a long error message, a path):
    the limit is the module's global, so it is raised for this read only."""
    old = csv.field_size_limit()
    csv.field_size_limit(max(old, len(text) + 1))
    try:
        return list(csv.reader(io.StringIO(text, newline="")))
    finally:
        csv.field_size_limit(old)


def _parse_stream(text, fmt, path):
    """Rows of CSV or JSON-lines text written by this module."""
    def bad(i, why):
        return EstimatorError(f"{path}: line {i} is not a row of sunangle batch results "
                              f"({why}); give another RESULTS file or --force to start over")

    rows = []
    if fmt == "csv":
        records = _csv_records(text)
        if records and tuple(records[0]) != NAMES:
            raise bad(1, "other columns: written by another version?")
        for i, rec in enumerate(records[1:], 2):
            if len(rec) != len(NAMES):
                raise bad(i, f"{len(rec)} cells, not {len(NAMES)}")
            rows.append(dict(zip(NAMES, rec)))
    else:
        for i, line in enumerate(text.splitlines(), 1):
            try:
                rec = json.loads(line)
            except ValueError:
                raise bad(i, "not JSON") from None
            if not isinstance(rec, dict) or set(rec) != set(NAMES):
                raise bad(i, "other columns: written by another version?")
            rows.append(rec)
    try:
        return [normalize(r) for r in rows]
    except (ValueError, TypeError, KeyError) as exc:
        raise bad(len(rows), f"a cell of the wrong type: {exc}") from None


def _parquet_schema():
    pa = optional_module("pyarrow", "parquet")
    kinds = {_S: pa.string(), _I: pa.int64(), _F: pa.float64(), _B: pa.bool_()}
    return pa.schema([(n, kinds[t]) for n, t in COLUMNS])


def _read_parquet(path):
    pq = optional_module("pyarrow.parquet", "parquet")
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow's errors have no common base
        raise EstimatorError(f"{path}: cannot read it as Parquet ({exc}); give another "
                             "RESULTS file or --force to start over") from None
    if tuple(table.column_names) != NAMES:
        raise EstimatorError(f"{path}: other columns (written by another version?); give "
                             "another RESULTS file or --force to start over")
    return [normalize(r) for r in table.to_pylist()]


def read_results(path):
    """The rows of a RESULTS file (with a Parquet file's journal, if a run left one)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in RESULT_FORMATS:
        raise EstimatorError(f"{path}: results must end in one of {', '.join(RESULT_FORMATS)}")
    rows = []
    if ext == ".parquet":
        rows = _read_parquet(path) if os.path.exists(path) else []
        path, ext = path + ".partial.jsonl", ".jsonl"
        if not os.path.exists(path):
            return rows
    with open(path, "rb") as f:
        text, _ = _complete_text(f.read(), path)
    return rows + _parse_stream(text, ext[1:], path)


def _fsync_folder(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _replace(path, write, keep=False):
    """Write a file through `write(binary file)` and put it at `path` atomically, durably.

    keep: return the new file open and locked (taken before it is placed, so no other
    run can lock the file at `path` in between); else None.
    """
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    f = os.fdopen(fd, "r+b")
    try:
        if keep:
            _lock(f, path)
        write(f)
        f.flush()
        os.fsync(f.fileno())
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        f.close()
        raise
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    _fsync_folder(folder)
    if not keep:
        f.close()
        return None
    return f


def _lock(fh, path):
    if fcntl is None:
        return
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise OutputExistsError(f"{path}: another sunangle batch is writing it; wait for it "
                                "to end or choose another file") from None


def _open_locked(path, create):
    """`path` opened for appending and locked, or OutputExistsError: the file at `path`
    once the lock is held (another run may have replaced or removed it meanwhile)."""
    flags = os.O_RDWR | os.O_APPEND | (os.O_CREAT | os.O_EXCL if create else 0)
    fh = os.fdopen(os.open(path, flags, 0o666), "r+b", buffering=0)
    _lock(fh, path)
    try:
        same = os.path.samestat(os.fstat(fh.fileno()), os.stat(path))
    except FileNotFoundError:
        same = False
    if not same:
        fh.close()
        raise OutputExistsError(f"{path}: was replaced while this run opened it (another "
                                "sunangle batch?); wait for it to end or choose another file")
    return fh


def _why(exc):
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the device"
    if exc.errno == errno.EFBIG:
        return "the file-size limit is reached"
    return exc.strerror or str(exc)


# ------------------------------------------------------------------ RESULTS
class ResultsFile:
    """RESULTS while a batch writes it (the rules are in the module docstring).

    Use as a context manager: :meth:`start` (reads what is there, returns the
    rows kept), :meth:`append` per finished photo, :meth:`finish` with all rows.
    """

    def __init__(self, path, *, resume=False, force=False):
        self.path = os.fspath(path)
        ext = os.path.splitext(self.path)[1].lower()
        if ext not in RESULT_FORMATS:
            raise OutputExistsError(f"{self.path}: results must end in one of "
                                    f"{', '.join(RESULT_FORMATS)}")
        self.parquet = ext == ".parquet"
        if self.parquet:
            _parquet_schema()  # pyarrow is there, before any work
        self.journal = self.path + ".partial.jsonl" if self.parquet else self.path
        self.fmt = "jsonl" if self.parquet else ext[1:]
        self.resume, self.force = resume, force
        there = [p for p in {self.path, self.journal} if os.path.lexists(p)]
        if there and not (resume or force):
            raise OutputExistsError(f"{there[0]}: already exists; pass --resume to continue "
                                    "it or --force to start it over")
        for p in there:
            if os.path.islink(p) and not force:
                raise OutputExistsError(f"{p}: is a symbolic link; give the file itself")
        check_output([self.path], force=True, what="RESULTS")  # folder there and writable
        self.rows, self._done, self._fh = [], set(), None
        ref = weakref.ref(self)  # a forked worker must not hold RESULTS (nor its lock)
        os.register_at_fork(after_in_child=lambda: (f := ref()) is not None and f.close_in_child())
        self._running = self._finished = self._created = False

    def check_report(self, report, replace):
        check_output([report], replace, (".png", ".pdf", ".svg"), "the report")

    # ---- lifecycle
    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is not None and self._created and not self.rows:
            with contextlib.suppress(OSError):  # failed before the first photo: nothing left
                os.unlink(self.journal)
            self._close()
            return
        if self.parquet and self._running and not self._finished:
            try:  # interrupted: the rows so far become the Parquet file
                self._write_parquet(sort_rows(self.rows))
                os.unlink(self.journal)
            except Exception:  # noqa: BLE001 - the journal still holds every row
                pass
        self._close()

    def close_in_child(self):
        """In a forked child: close this copy of the descriptor (never unlock: the lock
        is the parent's, shared by the copies)."""
        if self._fh is not None:
            with contextlib.suppress(OSError, ValueError):
                self._fh.close()  # (close(2) only: no flush is pending, no unlock)
            self._fh = None

    def _close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def _open_stream(self, create):
        try:
            self._fh = _open_locked(self.journal, create)
        except FileExistsError:
            raise OutputExistsError(f"{self.journal}: was created meanwhile (another run?); "
                                    "pass --resume or --force") from None
        if create:
            _fsync_folder(os.path.dirname(os.path.abspath(self.journal)))
            self._start_stream()

    def _start_stream(self):
        """An empty stream: the CSV header (a failure leaves no file behind)."""
        try:
            if self.fmt == "csv":
                self._write(",".join(NAMES) + "\n")
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.unlink(self.journal)
            self._close()
            raise EstimatorError(f"{self.journal}: cannot write it ({_why(exc)}); nothing "
                                 "was written") from None

    def _open_over(self):
        """--force: the file there, locked first (a run writing it keeps it), then emptied."""
        for p in (self.path, self.journal):
            if os.path.islink(p):  # the link is replaced, not the file it points to
                os.unlink(p)
        for _ in range(3):  # created or removed by another run between two tries
            try:
                self._fh = _open_locked(self.journal, create=False)
            except FileNotFoundError:
                with contextlib.suppress(FileExistsError):
                    self._fh = _open_locked(self.journal, create=True)
            if self._fh is not None:
                break
        else:
            raise OutputExistsError(f"{self.journal}: another run keeps creating and removing "
                                    "it; wait for it to end or choose another file")
        os.ftruncate(self._fh.fileno(), 0)
        if self.parquet and os.path.lexists(self.path):
            os.unlink(self.path)
        self._start_stream()

    def _write(self, text):
        """Append `text` whole and fsync it; on a failure the file is cut back to before it
        (a full disk or a size limit leaves no row cut mid-field), and OSError propagates."""
        fd = self._fh.fileno()
        end = os.lseek(fd, 0, os.SEEK_END)
        try:
            view = memoryview(text.encode("utf-8"))
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        except OSError:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, end)
                os.fsync(fd)
            raise

    # ---- the run
    def start(self, photos, options):
        """Open RESULTS for this run; return the rows kept from an earlier run."""
        if not self.resume:
            if self.force:
                self._open_over()
            else:
                self._open_stream(create=True)
            self._running = self._created = True
            return []
        old, cut = self._read_for_resume()
        _check_same_options(old, options, self.path)
        keys = {}
        for p in photos:
            try:
                st = os.stat(p)
                keys[p] = (st.st_size, st.st_mtime_ns)
            except OSError:
                keys[p] = None
        kept = [r for r in old if r["path"] not in keys
                or (r["status"] == "ok" and (r["size"], r["mtime_ns"]) == keys[r["path"]])]
        self._done = {r["path"] for r in kept if r["path"] in keys}
        self.rows = list(kept)
        if cut or len(kept) != len(old) or self.parquet:
            if self.parquet:  # the next run's rows go after the kept ones only
                self._write_parquet(kept)
            self._rewrite_stream(kept if not self.parquet else [])
        self._running = True
        return kept

    def _read_for_resume(self):
        if not os.path.exists(self.journal):
            self._open_stream(create=True)
            return (_read_parquet(self.path) if self.parquet and os.path.exists(self.path)
                    else []), False
        self._open_stream(create=False)
        self._fh.seek(0)
        text, cut = _complete_text(self._fh.read(), self.journal)
        rows = _parse_stream(text, self.fmt, self.journal)
        if self.parquet and os.path.exists(self.path):
            rows = _read_parquet(self.path) + rows
        return sort_rows(rows), cut or len(rows) != len(sort_rows(rows))

    def _rewrite_stream(self, rows):
        """The stream replaced by `rows`, atomically; the new file is locked before it is
        placed and the old one unlocked after, so no other run can slip in between."""
        head = ",".join(NAMES) + "\n" if self.fmt == "csv" else ""
        line = _csv_line if self.fmt == "csv" else _json_line
        fh = _replace(self.journal, lambda f: f.write((head + "".join(map(line, rows))).encode()),
                      keep=True)
        self._close()
        self._fh = fh

    def is_done(self, path):
        """True when a kept row covers this photo (same path, size and mtime, status ok)."""
        return path in self._done

    def append(self, row):
        """Write one finished photo's row, durably (flushed and fsync-ed)."""
        row = normalize(row)
        try:
            self._write(_csv_line(row) if self.fmt == "csv" else _json_line(row))
        except OSError as exc:
            n = len(self.rows)
            state = (f"it holds the {n} rows before it, whole: free some space and run the "
                     "same command with --resume" if n else
                     "nothing was written: free some space and run again")
            raise EstimatorError(f"{self.journal}: cannot write the row of {row['path']} "
                                 f"({_why(exc)}); {state}") from None
        self.rows.append(row)

    def finish(self, rows):
        """The run is complete: RESULTS rewritten with `rows` (sorted), atomically."""
        try:
            if self.parquet:
                self._write_parquet(rows)
                os.unlink(self.journal)  # while it is locked: no other run has opened it
            else:
                self._rewrite_stream(rows)
        except OSError as exc:
            raise EstimatorError(
                f"{self.path}: cannot write it sorted ({_why(exc)}); {self.journal} holds "
                "every row, whole, in the order the photos finished: free some space and run "
                "the same command with --resume") from None
        finally:
            self._close()
        self._finished = True

    def _write_parquet(self, rows):
        pq = optional_module("pyarrow.parquet", "parquet")
        pa = optional_module("pyarrow", "parquet")
        table = pa.Table.from_pylist(rows, schema=_parquet_schema())
        _replace(self.path, lambda f: pq.write_table(table, f))


def _check_same_options(rows, options, path):
    """Resumed rows must have been measured the way the rest will be."""
    for r in rows:
        if r["status"] != "ok":
            continue
        for col, want, flag in (("method", options.method, "--method"),
                                ("band", options.band, "--band"),
                                ("luminance_ratio", options.luminance_ratio, "--luminance-ratio")):
            if want is not None and r[col] != want:
                raise EstimatorError(f"{path}: its rows were measured with {flag} {r[col]}, "
                                     f"this run asks for {want}; resume with the same options "
                                     "or pass --force to start over")
        return
