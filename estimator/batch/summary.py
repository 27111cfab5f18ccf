"""What a batch says at its end: the combined estimate over its photos and the summary.

The combined estimate (:func:`combine`) is the inverse-variance weighted mean of
ln(solid angle) over the ``ok`` rows without flags, weighted by each photo's
statistical variance, with a chi-square test of their consistency; the systematic
part of the intervals (the luminance band's, K's interval), common to the photos of
one camera, is added once to the combined interval. ``imprecise`` never keeps a row
out (the weights already count a wide interval); the flags a user accepts
(``--combine-flags-allowed``) do not either, and the summary says so. Without a
combined estimate, :func:`why_not_combined` gives the reason: which flags kept the
photos out, and the option that would accept them.
"""

from __future__ import annotations

import collections
import datetime as dt
import math
import os
import re
import statistics
from dataclasses import dataclass, field

from ..errors import BatchInputError
from ..stats.distributions import chi2_sf, normal_ppf

__all__ = [
    "COMBINE_IGNORES",
    "P_CONSISTENT",
    "BatchSummary",
    "Combined",
    "combine",
    "parse_flag_list",
    "series_axis",
    "why_not_combined",
]

#: Below this chi-square p-value the photos disagree beyond their intervals.
P_CONSISTENT = 0.01
#: Flags that never keep a row out of the combined estimate.
COMBINE_IGNORES = frozenset({"imprecise"})
#: Photos named by file in the summary's "combined from" line.
MAX_NAMES = 10


def parse_flag_list(text):
    """``--combine-flags-allowed FLAG,...``: flag names (lower case, digits, _), or exit 2."""
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    bad = [t for t in names if not re.fullmatch(r"[a-z][a-z0-9_]*", t)]
    if not names or bad:
        raise BatchInputError(f"--combine-flags-allowed takes flag names separated by commas "
                              f"(as in RESULTS' flags column, e.g. coloured_surface,"
                              f"illumination_gradient), got {text!r}")
    return tuple(dict.fromkeys(names))


def _flags(row):
    return set(filter(None, row["flags"].split(";")))


def _names(paths):
    names = [os.path.basename(p) for p in paths[:MAX_NAMES]]
    more = len(paths) - len(names)
    return ", ".join(names) + (f" and {more} more" if more else "")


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
        Rows left out, by reason: ``failed``, ``flagged``, ``no interval``, ``duplicate``
        (a copy of a photo already in: the same size and the same numbers to the last bit,
        which two photos never give; counting it would narrow the interval falsely).
    paths : tuple of str
        The photos combined.
    kept_out_by : dict
        Flag -> number of ok rows it kept out (a row with two such flags counts
        under both).
    allowed : tuple of str
        The flags the user accepted; ``n_allowed`` rows in the estimate carry one.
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
    kept_out_by: dict = field(default_factory=dict)
    allowed: tuple = ()
    n_allowed: int = 0

    @property
    def df(self):
        return self.n - 1

    @property
    def consistent(self):
        return self.p_value is None or self.p_value >= P_CONSISTENT

    def verdict(self):
        """The chi-square test's verdict, in words."""
        if self.p_value is None:
            return "one photo: no consistency test"
        if self.consistent:
            return (f"chi2 {self.chi2:.3g} on {self.df} df, p = {self.p_value:.2g}: "
                    "consistent within their intervals")
        return (f"the photos disagree beyond their intervals (chi2 {self.chi2:.3g} on "
                f"{self.df} df, p = {self.p_value:.2g}): the error is scaled by "
                f"{self.scale:.3g}")

    def describe(self):
        lo, hi = self.solid_angle_ci_sr
        text = (f"{self.solid_angle_sr:.4g} sr [{lo:.4g}, {hi:.4g}] "
                f"({100 * self.confidence:.0f}%) from {self.n} photo{'s' * (self.n != 1)}; "
                + self.verdict())
        if self.n_allowed:
            text += (f"; {self.n_allowed} of them flagged {', '.join(self.allowed)}, accepted "
                     "(--combine-flags-allowed)")
        left = ", ".join(f"{v} {k}" for k, v in self.excluded.items() if v)
        if left and self.kept_out_by:
            left += " (" + ", ".join(f"{k} {v}" for k, v in self.kept_out_by.items()) + ")"
        return text + (f"; left out: {left}" if left else "")

    def to_dict(self):
        return {"n": self.n, "solid_angle_sr": self.solid_angle_sr,
                "solid_angle_ci_sr": list(self.solid_angle_ci_sr),
                "solid_angle_ci_statistical_sr": list(self.solid_angle_ci_statistical_sr),
                "confidence": self.confidence, "chi2": self.chi2, "df": self.df,
                "p_value": self.p_value, "consistent": self.consistent, "scale": self.scale,
                "verdict": self.verdict(), "excluded": dict(self.excluded),
                "kept_out_by_flag": dict(self.kept_out_by), "flags_allowed": list(self.allowed),
                "n_allowed": self.n_allowed, "paths": list(self.paths),
                "summary": self.describe()}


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


def _same_data(row):
    """What two copies of one photo share, to the last bit (two photos never do): the file's
    size and the measurement's numbers."""
    return tuple(row[k] for k in ("size", "ratio", "log_ratio_se_statistical", "n_lit",
                                  "n_shadow", "solid_angle_sr"))


def _sort_out(rows, allowed, z):
    """(used [(x, se, tot)], their paths, excluded counts, kept_out_by, n_allowed)."""
    ignore = COMBINE_IGNORES | set(allowed)
    excluded = {"failed": 0, "flagged": 0, "no interval": 0, "duplicate": 0}
    kept_out = collections.Counter()
    used, paths, n_allowed, seen = [], [], 0, set()
    for r in rows:
        flags = _flags(r) if r["status"] == "ok" else set()
        if r["status"] != "ok":
            excluded["failed"] += 1
        elif flags - ignore:
            excluded["flagged"] += 1
            kept_out.update(sorted(flags - ignore))
        elif (e := _log_errors(r, z)) is None:
            excluded["no interval"] += 1
        elif (key := _same_data(r)) in seen:  # a copy of a photo is not a second photo
            excluded["duplicate"] += 1
        else:
            seen.add(key)
            used.append(e)
            paths.append(r["path"])
            n_allowed += bool(flags & set(allowed))
    by_count = sorted(kept_out.items(), key=lambda kv: (-kv[1], kv[0]))  # the most first
    return used, paths, excluded, dict(by_count), n_allowed


def combine(rows, allowed=()):
    """Combine the ok rows without flags (but `allowed` ones) into one solid angle; None
    when no row qualifies (:func:`why_not_combined` says why)."""
    allowed = tuple(allowed)
    conf = next((r["confidence"] for r in rows if r["confidence"]), 0.95)
    z = normal_ppf(0.5 + conf / 2)
    used, paths, excluded, kept_out, n_allowed = _sort_out(rows, allowed, z)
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
                    paths=tuple(paths), kept_out_by=kept_out, allowed=allowed,
                    n_allowed=n_allowed)


def why_not_combined(rows, allowed=()):
    """Why :func:`combine` gave nothing: one sentence with the way on."""
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return "no ok photo to combine"
    _, _, excluded, kept_out, _ = _sort_out(rows, tuple(allowed), 1.96)
    if kept_out:
        names = ",".join(kept_out)
        accepted = f" (accepted: {', '.join(allowed)})" if allowed else ""
        return (f"every ok photo is flagged{accepted}: kept out by "
                + ", ".join(f"{k} ({v} photo{'s' * (v != 1)})" for k, v in kept_out.items())
                + f"; if these do not bias your photos, accept them with "
                f"--combine-flags-allowed {names}")
    return (f"no ok photo has a usable interval ({excluded['no interval']} without one: a "
            "ratio too close to the sky's)")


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


# ------------------------------------------------------------------ the summary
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
    not_combined: str = ""           # why there is no combined estimate
    notes: tuple = ()                # what the batch chose for the user (workers capped...)

    @property
    def exit_code(self):
        return 1 if self.n_failed else 0

    def lines(self, max_failures=10):
        """The summary as text: failures (one line each), then the counts and the estimate."""
        out = [f"failed: {msg}" for _, msg in self.failures[:max_failures]]
        if len(self.failures) > max_failures:
            out.append(f"... and {len(self.failures) - max_failures} more error rows in "
                       f"{self.results}")
        out += [f"note: {n}" for n in self.notes]
        done = (f"{self.n_measured} measured now, {self.n_resumed} already in the results"
                if self.n_resumed else f"{self.n_measured} measured")
        out.append(f"{self.results}: {self.n_rows} photos ({done}): {self.n_ok} ok "
                   f"({self.n_flagged} flagged), {self.n_failed} failed"
                   + (f"; {_count(self.n_skipped_files, 'file')} of other types skipped"
                      if self.n_skipped_files else ""))
        if self.combined is not None:
            out.append("combined: " + self.combined.describe())
            out.append("combined from: " + _names(list(self.combined.paths)))
        else:
            out.append("combined: none: " + (self.not_combined or "no ok photo to combine"))
        if self.report:
            out.append(f"report: {self.report}")
        return out

    def to_dict(self):
        d = {k: getattr(self, k) for k in ("results", "n_rows", "n_ok", "n_failed", "n_flagged",
                                           "n_measured", "n_resumed", "n_skipped_files",
                                           "report")}
        d["failures"] = [{"path": p, "error": m} for p, m in self.failures]
        d["combined"] = self.combined.to_dict() if self.combined is not None else None
        d["not_combined"] = self.not_combined or None
        d["notes"] = list(self.notes)
        return d


def _count(n, noun):
    """'1 file', '2 files'."""
    return f"{n} {noun}{'' if n == 1 else 's'}"
