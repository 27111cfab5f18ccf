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

The combined estimate (:func:`combine`) is the inverse-variance weighted mean of
ln(solid angle) over the ``ok`` rows without flags (``imprecise`` does not
exclude a row: the weights already count a wide interval), weighted by each
photo's statistical variance, with a chi-square test of their consistency; the
systematic part of the intervals (the luminance band's, K's interval), common to
the photos of one camera, is added once to the combined interval.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import importlib
import io
import json
import math
import os
import statistics
import tempfile
from dataclasses import dataclass

try:
    import fcntl
except ImportError:  # not POSIX: RESULTS is then not locked against a second run
    fcntl = None

from ..errors import EstimatorError, OutputExistsError
from ..io.atomic import check_output
from ..stats.distributions import chi2_sf, normal_ppf

__all__ = ["BatchSummary", "COLUMNS", "RESULT_FORMATS", "Combined", "ResultsFile", "blank_row", "combine",
           "read_results", "result_row", "optional_module", "series_axis", "sort_rows",
           "P_CONSISTENT"]

RESULT_FORMATS = (".csv", ".jsonl", ".parquet")
#: Below this chi-square p-value the photos disagree beyond their intervals.
P_CONSISTENT = 0.01
#: Flags that do not keep a row out of the combined estimate.
COMBINE_IGNORES = frozenset({"imprecise"})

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
    row["truth_ratio"], row["truth_solid_angle_sr"] = truth.get("ratio"), truth.get("solid_angle_sr")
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


def _parse_stream(text, fmt, path):
    """Rows of CSV or JSON-lines text written by this module."""
    def bad(i, why):
        return EstimatorError(f"{path}: line {i} is not a row of sunangle batch results "
                              f"({why}); give another RESULTS file or --force to start over")

    rows = []
    if fmt == "csv":
        records = list(csv.reader(io.StringIO(text, newline="")))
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


def _replace(path, write):
    """Write a file through `write(binary file)` and put it at `path` atomically, durably."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    _fsync_folder(folder)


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
        self._running = self._finished = self._created = False

    def check_report(self, report, replace):
        check_output([report], replace, (".png", ".pdf", ".svg"), "the report")

    # ---- lifecycle
    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is not None and self._created and not self.rows:
            self._close()  # failed before the first photo: leave nothing behind
            with contextlib.suppress(OSError):
                os.unlink(self.journal)
            return
        if self.parquet and self._running and not self._finished:
            try:  # interrupted: the rows so far become the Parquet file
                self._close()
                self._write_parquet(sort_rows(self.rows))
            except Exception:  # noqa: BLE001 - the journal still holds every row
                pass
        self._close()

    def _close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def _open_stream(self, create):
        flags = os.O_RDWR | os.O_APPEND | (os.O_CREAT | os.O_EXCL if create else 0)
        try:
            fd = os.open(self.journal, flags, 0o666)
        except FileExistsError:
            raise OutputExistsError(f"{self.journal}: was created meanwhile (another run?); "
                                    "pass --resume or --force") from None
        fh = os.fdopen(fd, "r+b", buffering=0)
        if fcntl is not None:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                raise OutputExistsError(f"{self.journal}: another sunangle batch is writing "
                                        "it; wait for it to end or choose another file") from None
        self._fh = fh
        if create:
            _fsync_folder(os.path.dirname(os.path.abspath(self.journal)))
            if self.fmt == "csv":
                self._write(",".join(NAMES) + "\n")

    def _write(self, text):
        self._fh.write(text.encode("utf-8"))
        os.fsync(self._fh.fileno())

    # ---- the run
    def start(self, photos, options):
        """Open RESULTS for this run; return the rows kept from an earlier run."""
        if not self.resume:
            for p in (self.path, self.journal) if self.force else ():
                if os.path.lexists(p):
                    os.unlink(p)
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
            self._close()  # the next run's rows go after the kept ones only
            journal_rows = kept if not self.parquet else []
            if self.parquet:
                self._write_parquet(kept)
            self._rewrite_stream(journal_rows)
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
        head = ",".join(NAMES) + "\n" if self.fmt == "csv" else ""
        line = _csv_line if self.fmt == "csv" else _json_line
        _replace(self.journal, lambda f: f.write((head + "".join(map(line, rows))).encode()))
        self._open_stream(create=False)

    def is_done(self, path):
        """True when a kept row covers this photo (same path, size and mtime, status ok)."""
        return path in self._done

    def append(self, row):
        """Write one finished photo's row, durably (flushed and fsync-ed)."""
        row = normalize(row)
        self._write(_csv_line(row) if self.fmt == "csv" else _json_line(row))
        self.rows.append(row)

    def finish(self, rows):
        """The run is complete: RESULTS rewritten with `rows` (sorted), atomically."""
        self._close()
        if self.parquet:
            self._write_parquet(rows)
        else:
            self._rewrite_stream(rows)
            self._close()
        self._finished = True

    def _write_parquet(self, rows):
        pq = optional_module("pyarrow.parquet", "parquet")
        pa = optional_module("pyarrow", "parquet")
        table = pa.Table.from_pylist(rows, schema=_parquet_schema())
        _replace(self.path, lambda f: pq.write_table(table, f))
        if os.path.exists(self.journal) and self._fh is None:
            os.unlink(self.journal)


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


@dataclass(frozen=True)
class BatchSummary:
    """What a batch did: counts over every row of RESULTS, and the combined estimate."""

    results: str
    n_rows: int
    n_ok: int
    n_failed: int
    n_flagged: int
    n_measured: int
    n_resumed: int
    n_skipped_files: int
    combined: object = None          # Combined or None
    failures: tuple = ()             # (path, message) of the error rows
    report: str | None = None

    @property
    def exit_code(self):
        return 1 if self.n_failed else 0

    def lines(self, max_failures=10):
        """The summary as text: failures (one line each), then the counts and the estimate."""
        out = [f"failed: {msg}" for _, msg in self.failures[:max_failures]]
        if len(self.failures) > max_failures:
            out.append(f"... and {len(self.failures) - max_failures} more error rows in "
                       f"{self.results}")
        done = (f"{self.n_measured} measured now, {self.n_resumed} already in the results"
                if self.n_resumed else f"{self.n_measured} measured")
        out.append(f"{self.results}: {self.n_rows} photos ({done}): {self.n_ok} ok "
                   f"({self.n_flagged} flagged), {self.n_failed} failed"
                   + (f"; {self.n_skipped_files} files of other types skipped"
                      if self.n_skipped_files else ""))
        out.append("combined: " + (self.combined.describe() if self.combined is not None
                                   else "no ok photo without flags to combine"))
        if self.report:
            out.append(f"report: {self.report}")
        return out

    def to_dict(self):
        d = {k: getattr(self, k) for k in ("results", "n_rows", "n_ok", "n_failed", "n_flagged",
                                           "n_measured", "n_resumed", "n_skipped_files",
                                           "report")}
        d["failures"] = [{"path": p, "error": m} for p, m in self.failures]
        d["combined"] = self.combined.to_dict() if self.combined is not None else None
        return d


# ------------------------------------------------------------------ combined estimate
@dataclass(frozen=True)
class Combined:
    """The solid angle of the sun from a series of photos (see :func:`combine`).

    Attributes
    ----------
    n : int
        Photos combined.
    solid_angle_sr : float
        exp of the weighted mean of ln(solid angle). [sr]
    solid_angle_ci_sr, solid_angle_ci_statistical_sr : (float, float)
        Interval with the common systematic added, and without it. [sr]
    confidence : float
    chi2, p_value : float or None
        Chi-square of the photos about the mean (statistical variances) and
        its upper-tail probability with ``n - 1`` degrees of freedom.
    scale : float
        sqrt(chi2/df) when the photos disagree (p < P_CONSISTENT): the factor
        applied to the statistical error; 1 otherwise.
    excluded : dict
        Rows left out, by reason: ``failed``, ``flagged``, ``no interval``.
    paths : tuple of str
        The photos combined.
    """

    n: int
    solid_angle_sr: float
    solid_angle_ci_sr: tuple
    solid_angle_ci_statistical_sr: tuple
    confidence: float
    chi2: float | None
    p_value: float | None
    scale: float
    excluded: dict
    paths: tuple = ()

    @property
    def df(self):
        return self.n - 1

    @property
    def consistent(self):
        return self.p_value is None or self.p_value >= P_CONSISTENT

    def describe(self):
        lo, hi = self.solid_angle_ci_sr
        text = (f"{self.solid_angle_sr:.4g} sr [{lo:.4g}, {hi:.4g}] "
                f"({100 * self.confidence:.0f}%) from {self.n} photo{'s' * (self.n != 1)}")
        if self.p_value is None:
            text += "; one photo: no consistency test"
        elif self.consistent:
            text += (f"; chi2 {self.chi2:.3g} on {self.df} df, p = {self.p_value:.2g}: "
                     "consistent within their intervals")
        else:
            text += (f"; the photos disagree beyond their intervals (chi2 {self.chi2:.3g} on "
                     f"{self.df} df, p = {self.p_value:.2g}): the error is scaled by "
                     f"{self.scale:.3g}")
        left = ", ".join(f"{v} {k}" for k, v in self.excluded.items() if v)
        return text + (f"; left out: {left}" if left else "")

    def to_dict(self):
        return {"n": self.n, "solid_angle_sr": self.solid_angle_sr,
                "solid_angle_ci_sr": list(self.solid_angle_ci_sr),
                "solid_angle_ci_statistical_sr": list(self.solid_angle_ci_statistical_sr),
                "confidence": self.confidence, "chi2": self.chi2, "df": self.df,
                "p_value": self.p_value, "consistent": self.consistent, "scale": self.scale,
                "excluded": dict(self.excluded), "summary": self.describe()}


def _log_errors(r, z):
    """(ln solid angle, statistical SE, total SE) of an ok row, or None."""
    om, lo, hi = r["solid_angle_sr"], r["solid_angle_ci_sr_lo"], r["solid_angle_ci_sr_hi"]
    se_ratio, ratio = r["log_ratio_se_statistical"], r["ratio"]
    vl, vs = r["sky_view_lit"] or 1.0, r["sky_view_shadow"] or 1.0
    if None in (om, lo, hi, se_ratio, ratio) or not (0 < lo <= om <= hi) or ratio * vs <= vl:
        return None
    # ln(Omega) = ln(r V_s - V_l) + const: d ln(Omega) / d ln(r) = r V_s / (r V_s - V_l)
    se_stat = se_ratio * ratio * vs / (ratio * vs - vl)
    if not se_stat > 0:
        return None
    return math.log(om), se_stat, (math.log(hi) - math.log(lo)) / (2 * z)


def combine(rows):
    """Combine the ok rows without flags into one solid angle (None when there is none)."""
    excluded = {"failed": 0, "flagged": 0, "no interval": 0}
    used, paths = [], []
    conf = next((r["confidence"] for r in rows if r["confidence"]), 0.95)
    z = normal_ppf(0.5 + conf / 2)
    for r in rows:
        if r["status"] != "ok":
            excluded["failed"] += 1
        elif set(filter(None, r["flags"].split(";"))) - COMBINE_IGNORES:
            excluded["flagged"] += 1
        elif (e := _log_errors(r, z)) is None:
            excluded["no interval"] += 1
        else:
            used.append(e)
            paths.append(r["path"])
    if not used:
        return None
    w = [1 / se**2 for _, se, _ in used]
    mean = sum(wi * x for wi, (x, _, _) in zip(w, used)) / sum(w)
    se = math.sqrt(1 / sum(w))
    chi2 = p = None
    scale = 1.0
    if len(used) > 1:
        chi2 = sum(wi * (x - mean) ** 2 for wi, (x, _, _) in zip(w, used))
        p = chi2_sf(chi2, len(used) - 1)
        if p < P_CONSISTENT:
            scale = max(1.0, math.sqrt(chi2 / (len(used) - 1)))
    sys_var = statistics.median(max(0.0, tot**2 - s**2) for _, s, tot in used)
    stat = scale * se
    total = math.sqrt(stat**2 + sys_var)
    return Combined(n=len(used), solid_angle_sr=math.exp(mean),
                    solid_angle_ci_sr=(math.exp(mean - z * total), math.exp(mean + z * total)),
                    solid_angle_ci_statistical_sr=(math.exp(mean - z * stat),
                                                   math.exp(mean + z * stat)),
                    confidence=conf, chi2=chi2, p_value=p, scale=scale, excluded=excluded,
                    paths=tuple(paths))


def series_axis(rows):
    """(x, label) of the ok rows for the series figure: capture time when the photos
    have different ones, else the sun's incidence when it varies, else None (photo order)."""
    ok = [r for r in rows if r["status"] == "ok" and r["solid_angle_sr"] is not None]
    try:
        times = [dt.datetime.fromisoformat(r["capture_time"]) for r in ok]
    except (TypeError, ValueError):
        times = []
    if len(set(times)) > 1:
        return times, "capture time"
    inc = [r["sun_incidence_deg"] for r in ok]
    if None not in inc and len(set(inc)) > 1:
        return inc, "sun incidence on the surface (the zenith angle on level ground) [deg]"
    return None
