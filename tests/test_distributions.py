"""estimator.stats.distributions against SciPy, closed forms and series, and its import cost."""

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from estimator.stats import distributions as D
from estimator.stats.distributions import chi2_sf, normal_ppf, t_cdf, t_ppf

MODULE = Path(D.__file__)


def _relerr(got, want):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    return np.abs(got - want) / np.abs(want)


def _tail_grid(lo, n):
    """Probabilities log-spaced from `lo` to 0.4 in both tails."""
    p = np.logspace(math.log10(lo), math.log10(0.4), n)
    return np.concatenate([p, 1.0 - p])


# ---------------------------------------------------------------------- normal

def test_normal_ppf_matches_scipy():
    q = np.concatenate([np.logspace(-300, -1, 150), np.linspace(0.01, 0.99, 199),
                        1.0 - np.logspace(-16, -1, 80)])
    q = q[q != 0.5]
    got = [normal_ppf(float(v)) for v in q]
    assert _relerr(got, stats.norm.ppf(q)).max() < 5e-15


def test_normal_ppf_known_values_and_symmetry():
    assert normal_ppf(0.975) == pytest.approx(1.959963984540054, rel=1e-15)
    assert normal_ppf(0.5) == 0.0
    for k in range(2, 53, 3):  # q and 1 - q both exact
        q = 2.0**-k
        assert normal_ppf(q) == -normal_ppf(1.0 - q)


# --------------------------------------------------------------- Student t ppf

DF_GRID = np.concatenate([np.logspace(math.log10(0.5), 6, 45),
                          [1, 2, 3, 4, 5, 7.3, 10, 29, 30, 31, 100, 1e5, 1e6]])


def test_t_ppf_matches_scipy_on_log_grid():
    # |q - 1/2| >= 0.1 here: nearer the median SciPy's stdtrit loses digits
    # for small integer df (down to 1e-5 at df = 1, q = 1/2 + 1e-12), which
    # test_t_ppf_near_median checks against the series instead.
    q = _tail_grid(1e-6, 40)
    worst = 0.0
    for df in DF_GRID:
        got = [t_ppf(float(v), float(df)) for v in q]
        worst = max(worst, _relerr(got, stats.t.ppf(q, df)).max())
    assert worst < 1e-10


@pytest.mark.parametrize("df", [0.5, 1.0, 1.5, 3.0, 4.0, 10.0, 100.0])
def test_t_ppf_near_median_matches_series(df):
    # C(t) = P(0 < T < t) = f0 (t - (df+1) t^3 / (6 df) + O(t^5)), so
    # t = t0 (1 + (df+1) t0^2 / (6 df)) with t0 = C / f0.
    f0 = math.exp(math.lgamma((df + 1) / 2) - math.lgamma(df / 2)) / math.sqrt(df * math.pi)
    for d in (1e-12, 1e-9, 1e-7, -1e-7):
        q = 0.5 + d
        c = q - 0.5  # exact
        t0 = c / f0
        want = t0 * (1 + (df + 1) * t0 * t0 / (6 * df))
        assert abs(t_ppf(q, df) / want - 1) < 1e-12


def test_t_ppf_df1_is_cauchy():
    for q in np.linspace(0.01, 0.99, 99):
        if q != 0.5:
            assert abs(t_ppf(q, 1) / math.tan(math.pi * (q - 0.5)) - 1) < 1e-13
    # the closed form against the general iteration just beside df = 1
    for q in _tail_grid(1e-6, 15):
        assert abs(t_ppf(q, 1) / t_ppf(q, 1 + 1e-13) - 1) < 1e-10


def test_t_ppf_df2_closed_form():
    for q in _tail_grid(1e-6, 20):
        want = (2 * q - 1) / math.sqrt(2 * q * (1 - q))
        assert abs(t_ppf(q, 2) / want - 1) < 1e-13
        assert abs(t_ppf(q, 2) / t_ppf(q, 2 * (1 + 1e-13)) - 1) < 1e-10


def test_t_ppf_inverts_t_cdf():
    for df in (0.5, 1.3, 2.5, 7.3, 45.0, 5e3, 1e6):
        for q in _tail_grid(1e-12, 12):
            p = min(q, 1 - q)
            t = t_ppf(q, df)
            back = t_cdf(t, df)
            assert abs(min(back, 1 - back) / p - 1) < 1e-12


def test_t_ppf_large_df_is_normal():
    for q in (1e-300, 1e-6, 0.025, 0.3, 0.975):
        assert t_ppf(q, math.inf) == normal_ppf(q)
        assert t_ppf(q, 1e30) == normal_ppf(q)
        assert abs(t_ppf(q, 1e20) / normal_ppf(q) - 1) < 5e-15
    z = normal_ppf(0.975)  # Cornish-Fisher, A&S 26.7.5, first term
    assert abs(t_ppf(0.975, 1e8) - (z + (z**3 + z) / 4e8)) < 1e-14


def test_t_ppf_extremes():
    assert t_ppf(0.5, 3) == 0.0
    assert t_ppf(1e-300, 0.5) == -math.inf  # about -1e600
    assert t_ppf(1 - 1e-16, 0.01) == math.inf
    # far tail of df = 3: P(T > t) = 2 sqrt(3) / (pi t^3) (1 + O(1/t^2))
    assert t_ppf(1e-300, 3) == pytest.approx(-(2 * math.sqrt(3) / (math.pi * 1e-300))**(1 / 3),
                                             rel=1e-14)
    assert t_ppf(0.975, 10) == pytest.approx(2.228138851986274, rel=1e-14)


# --------------------------------------------------------------- Student t cdf

def test_t_cdf_matches_scipy():
    x = np.concatenate([-np.logspace(-2, 3, 30), np.logspace(-2, 3, 30)])
    worst = 0.0
    for df in DF_GRID:
        want = stats.t.cdf(x, df)
        keep = want > 1e-300
        got = [t_cdf(float(v), float(df)) for v in x[keep]]
        worst = max(worst, _relerr(got, want[keep]).max())
    # far tails (P ~ 1e-200) carry the conditioning of P on x: eps * x^2
    assert worst < 1e-11


def test_t_cdf_closed_forms():
    for x in np.concatenate([-np.logspace(-8, 8, 40), np.logspace(-8, 8, 40)]):
        cauchy = math.atan2(1.0, -x) / math.pi  # 1/2 + atan(x)/pi without cancellation
        assert abs(t_cdf(x, 1) / cauchy - 1) < 1e-14
        s = math.sqrt(2 + x * x)  # 1/2 + x / (2 s), rearranged without cancellation
        df2 = 1 / (s * (s - x)) if x < 0 else 1 - 1 / (s * (s + x))
        assert abs(t_cdf(x, 2) / df2 - 1) < 1e-14
    assert t_cdf(0.0, 3) == 0.5
    assert t_cdf(math.inf, 3) == 1.0 and t_cdf(-math.inf, 3) == 0.0
    assert t_cdf(1.5, math.inf) == pytest.approx(stats.norm.cdf(1.5), rel=1e-15)


# ------------------------------------------------------------------ chi-square

def test_chi2_sf_matches_scipy():
    worst = 0.0
    for df in np.concatenate([np.logspace(0, 5, 25), [1, 2, 3, 4, 5, 10, 1e5]]):
        x = np.concatenate([np.linspace(0, 10 * df + 100, 40),
                            df * np.logspace(-2, 0.8, 30),
                            df + math.sqrt(2 * df) * np.linspace(-6, 30, 30)])
        x = x[(x >= 0) & (x <= 10 * df + 100)]
        want = stats.chi2.sf(x, df)
        keep = want > 1e-300
        got = [chi2_sf(float(v), float(df)) for v in x[keep]]
        worst = max(worst, _relerr(got, want[keep]).max())
    assert worst < 1e-10


def test_chi2_sf_closed_forms():
    for x in np.logspace(-6, math.log10(1400), 60):
        assert abs(chi2_sf(x, 2) / math.exp(-x / 2) - 1) < 1e-12
        assert abs(chi2_sf(x, 1) / math.erfc(math.sqrt(x / 2)) - 1) < 1e-12
    assert chi2_sf(3.841458820694124, 1) == pytest.approx(0.05, rel=1e-14)


def test_chi2_sf_edges():
    assert chi2_sf(0.0, 3) == 1.0
    assert chi2_sf(-2.0, 3) == 1.0
    assert chi2_sf(-math.inf, 3) == 1.0
    assert chi2_sf(math.inf, 3) == 0.0
    assert chi2_sf(1e308, 3) == 0.0
    assert chi2_sf(5e-324, 1) == 1.0
    assert math.isnan(chi2_sf(math.nan, 3))
    assert math.isnan(chi2_sf(2.0, math.nan))


# ---------------------------------------------------------- arguments and types

@pytest.mark.parametrize("call, message", [
    (lambda: t_ppf(1.5, 3), "q must be in (0, 1), got 1.5"),
    (lambda: t_ppf(0.0, 3), "q must be in (0, 1), got 0.0"),
    (lambda: t_ppf(1, 3), "q must be in (0, 1), got 1.0"),
    (lambda: t_ppf(0.5, -1), "df must be > 0, got -1.0"),
    (lambda: t_ppf(0.5, 0), "df must be > 0, got 0.0"),
    (lambda: t_cdf(1.0, -2.5), "df must be > 0, got -2.5"),
    (lambda: normal_ppf(-0.1), "q must be in (0, 1), got -0.1"),
    (lambda: chi2_sf(1.0, 0), "df must be finite and > 0, got 0.0"),
    (lambda: chi2_sf(1.0, math.inf), "df must be finite and > 0, got inf"),
])
def test_bad_arguments_raise_value_error_naming_them(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert str(err.value) == message


def test_non_numbers_raise_type_error():
    with pytest.raises(TypeError, match="q must be a real number"):
        t_ppf("0.5", 3)
    with pytest.raises(TypeError, match="df must be a real number"):
        chi2_sf(1.0, None)


def test_nan_in_nan_out():
    for value in (t_ppf(math.nan, 3), t_ppf(0.3, math.nan), t_cdf(math.nan, 3),
                  t_cdf(1.0, math.nan), normal_ppf(math.nan)):
        assert math.isnan(value)


def test_numpy_scalars_in_python_floats_out():
    for value in (t_ppf(np.float64(0.975), np.int64(10)), t_cdf(np.float32(1.0), 4),
                  chi2_sf(np.float64(3.0), np.int32(2)), normal_ppf(np.float64(0.9)),
                  t_ppf(0.975, 1), t_ppf(0.975, 2)):
        assert type(value) is float


# --------------------------------------------------------------------- imports

def test_module_imports_only_math():
    tree = ast.parse(MODULE.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.add(node.module)
    assert names == {"math"}


def test_import_does_not_load_scipy():
    code = ("import sys, estimator.stats.distributions as d; "
            "print(d.t_ppf(0.975, 3.5), d.chi2_sf(3.0, 2)); "
            "print(' '.join(m for m in ('scipy', 'numpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=MODULE.parents[1], check=True).stdout.splitlines()
    assert "scipy" not in out[1].split()
