"""Student-t, chi-square and normal distribution functions without SciPy.

The command line needs one Student-t quantile (for a confidence interval) and
one chi-square upper-tail probability (for a consistency test) per run;
importing :mod:`scipy.stats` for them costs about 0.4 s. This module
computes them with the standard library :mod:`math` alone (it imports
nothing else) to a relative accuracy of about 1e-13 or better:

- :func:`normal_ppf`: Wichura's AS241 (PPND16) rational approximations [1]_.
- :func:`t_cdf`: the regularized incomplete beta function
  ``I_x(df/2, 1/2)``, by the continued fraction of [4]_ (eq. 26.5.8)
  evaluated with the modified Lentz algorithm [2]_, [3]_, [5]_, and, for
  large ``df`` away from the far tail, by the asymptotic expansion of
  DiDonato and Morris's BGRAT [6]_, whose error does not grow with ``df``.
- :func:`t_ppf`: Halley's iteration on the logarithm of the tail
  probability against the logarithm of ``t``, safeguarded by bisection,
  from Hill's approximation [7]_; closed forms for ``df`` 1 and 2.
- :func:`chi2_sf`: the regularized upper incomplete gamma function
  ``Q(df/2, x/2)``, by its series or continued fraction [5]_ (sec. 6.2),
  with the prefactor ``z**a exp(-z) / Gamma(a)`` formed from Stirling's
  series so that it stays accurate for large ``df``.

Scalars in, floats out. A NaN argument gives NaN; an argument outside the
domain raises :class:`ValueError` naming the value.

References
----------
.. [1] M. J. Wichura, "Algorithm AS 241: The percentage points of the
   normal distribution," *J. R. Stat. Soc. C (Appl. Stat.)*, vol. 37,
   no. 3, pp. 477-484, 1988, doi:10.2307/2347330.
.. [2] W. J. Lentz, "Generating Bessel functions in Mie scattering
   calculations using continued fractions," *Appl. Opt.*, vol. 15, no. 3,
   pp. 668-671, 1976, doi:10.1364/AO.15.000668.
.. [3] I. J. Thompson and A. R. Barnett, "Coulomb and Bessel functions of
   complex arguments and order," *J. Comput. Phys.*, vol. 64, no. 2,
   pp. 490-509, 1986, doi:10.1016/0021-9991(86)90046-X.
.. [4] M. Abramowitz and I. A. Stegun, *Handbook of Mathematical
   Functions*, NBS Applied Mathematics Series 55, 1964, eqs. 26.5.8 and
   26.7.1.
.. [5] W. H. Press, S. A. Teukolsky, W. T. Vetterling and B. P. Flannery,
   *Numerical Recipes: The Art of Scientific Computing*, 3rd ed.,
   Cambridge University Press, 2007, secs. 5.2, 6.2 and 6.4.
.. [6] A. R. DiDonato and A. H. Morris, "Algorithm 708: Significant digit
   computation of the incomplete beta function ratios," *ACM Trans. Math.
   Softw.*, vol. 18, no. 3, pp. 360-373, 1992, doi:10.1145/131766.131776
   (eqs. 9-9.6, routine BGRAT).
.. [7] G. W. Hill, "Algorithm 396: Student's t-quantiles," *Commun. ACM*,
   vol. 13, no. 10, pp. 619-620, 1970, doi:10.1145/355598.355600.
"""

import math

__all__ = ["normal_ppf", "t_cdf", "t_ppf", "chi2_sf"]

#: Above this many degrees of freedom Student's t equals the normal
#: distribution to double precision (their quantiles differ by a relative
#: ``(z**2 + 1) / (4 df)``, below 1e-22 for every double ``q``).
_DF_NORMAL = 1e25

#: Convergence tolerance of the continued fractions (two units in the last place).
_CF_EPS = 4.4e-16
#: Tiny number that stands in for a zero denominator in Lentz's algorithm.
_FPMIN = 1e-300

_LN_SQRT_PI = 0.5 * math.log(math.pi)
#: ln of the largest float, 1.7976931348623157e308.
_LN_MAX = 709.782712893384
_LN_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


# --------------------------------------------------------------------- arguments

def _real(value, name):
    """``float(value)``, or TypeError naming the argument."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None


def _check_df(df):
    if df <= 0:  # False for NaN, which the caller passes through
        raise ValueError(f"df must be > 0, got {df!r}")


# ----------------------------------------------------------------------- normal

# Wichura (1988), AS241 PPND16: numerator and denominator coefficients, lowest
# order first, for |q - 1/2| <= 0.425 (A, B), r = sqrt(-ln(min(q, 1 - q)))
# <= 5 (C, D) and r > 5 (E, F).
_AS241_A = (3.3871328727963666080e0, 1.3314166789178437745e2, 1.9715909503065514427e3,
            1.3731693765509461125e4, 4.5921953931549871457e4, 6.7265770927008700853e4,
            3.3430575583588128105e4, 2.5090809287301226727e3)
_AS241_B = (1.0, 4.2313330701600911252e1, 6.8718700749205790830e2, 5.3941960214247511077e3,
            2.1213794301586595867e4, 3.9307895800092710610e4, 2.8729085735721942674e4,
            5.2264952788528545610e3)
_AS241_C = (1.42343711074968357734e0, 4.63033784615654529590e0, 5.76949722146069140550e0,
            3.64784832476320460504e0, 1.27045825245236838258e0, 2.41780725177450611770e-1,
            2.27238449892691845833e-2, 7.74545014278341407640e-4)
_AS241_D = (1.0, 2.05319162663775882187e0, 1.67638483018380384940e0, 6.89767334985100004550e-1,
            1.48103976427480074590e-1, 1.51986665636164571966e-2, 5.47593808499534494600e-4,
            1.05075007164441684324e-9)
_AS241_E = (6.65790464350110377720e0, 5.46378491116411436990e0, 1.78482653991729133580e0,
            2.96560571828504891230e-1, 2.65321895265761230930e-2, 1.24266094738807843860e-3,
            2.71155556874348757815e-5, 2.01033439929228813265e-7)
_AS241_F = (1.0, 5.99832206555887937690e-1, 1.36929880922735805310e-1, 1.48753612908506148525e-2,
            7.86869131145613259100e-4, 1.84631831751005468180e-5, 1.42151175831644588870e-7,
            2.04426310338993978564e-15)


def _poly(coef, x):
    """Horner evaluation of ``sum(coef[k] * x**k)``."""
    s = 0.0
    for c in reversed(coef):
        s = s * x + c
    return s


def normal_ppf(q):
    """Quantile (inverse CDF) of the standard normal distribution.

    Wichura's algorithm AS241 (PPND16): rational approximations of degree
    7 in three ranges of ``q``, accurate to about 1e-16 relative [1]_.

    Parameters
    ----------
    q : float
        Probability, in (0, 1).

    Returns
    -------
    float
        ``z`` with ``Phi(z) = q``; NaN if `q` is NaN.

    Raises
    ------
    ValueError
        If `q` is not in (0, 1).
    """
    q = _real(q, "q")
    if not 0.0 < q < 1.0:
        if math.isnan(q):
            return math.nan
        raise ValueError(f"q must be in (0, 1), got {q!r}")
    return _normal_ppf(q)


def _normal_ppf(q):
    d = q - 0.5  # exact for q in [1/4, 3/4]
    if abs(d) <= 0.425:
        r = 0.180625 - d * d
        return d * _poly(_AS241_A, r) / _poly(_AS241_B, r)
    r = math.sqrt(-math.log(q if d < 0.0 else 1.0 - q))
    if r <= 5.0:
        r -= 1.6
        z = _poly(_AS241_C, r) / _poly(_AS241_D, r)
    else:
        r -= 5.0
        z = _poly(_AS241_E, r) / _poly(_AS241_F, r)
    return -z if d < 0.0 else z


# ------------------------------------------------------------ gamma-function aids

def _lgamma_half_ratio_tail(a):
    """``ln(Gamma(a + 1/2) / Gamma(a)) - ln(a) / 2`` for a >= 15.

    The asymptotic series ``sum (2**(1-2k) - 2) B_2k / (2k (2k-1) a**(2k-1))``
    (from Stirling's series with Bernoulli polynomials at 1/2); the first
    omitted term is below 1e-17 at a = 15.
    """
    i2 = 1.0 / (a * a)
    return (((((691.0 / 180224.0 * i2 - 31.0 / 18432.0) * i2 + 17.0 / 14336.0) * i2
              - 1.0 / 640.0) * i2 + 1.0 / 192.0) * i2 - 0.125) / a


def _lbeta_half(a):
    """``ln B(a, 1/2) = ln(sqrt(pi) Gamma(a) / Gamma(a + 1/2))`` to about 1e-15 absolute, a > 0.

    Below a = 15 the ratio is shifted up by ``Gamma(a + 1/2) / Gamma(a) =
    Gamma(a + n + 1/2) / Gamma(a + n) * prod_k (a + k) / (a + k + 1/2)``,
    which is more accurate than a difference of ``math.lgamma`` values.
    """
    ln_prod = 0.0
    if a < 1.0:  # the one factor that may be tiny
        ln_prod = math.log(a) - math.log(a + 0.5)
        a += 1.0
    prod = 1.0
    while a < 15.0:
        prod *= a / (a + 0.5)
        a += 1.0
    ln_prod += math.log(prod)
    return _LN_SQRT_PI - 0.5 * math.log(a) - _lgamma_half_ratio_tail(a) - ln_prod


def _stirling_correction(a):
    """``ln Gamma(a) - ((a - 1/2) ln a - a + ln(2 pi)/2)`` for a >= 10 (Stirling's series)."""
    i2 = 1.0 / (a * a)
    return ((((((1.0 / 156.0 * i2 - 691.0 / 360360.0) * i2 + 1.0 / 1188.0) * i2 - 1.0 / 1680.0)
              * i2 + 1.0 / 1260.0) * i2 - 1.0 / 360.0) * i2 + 1.0 / 12.0) / a


def _log1pmx(u):
    """``log(1 + u) - u`` without cancellation, for ``|u| <= 1/2``."""
    # log1p(u) = 2 atanh(s) with s = u / (2 + u), and u - 2 s = s u.
    s = u / (2.0 + u)
    s2 = s * s
    term = s * s2
    total = 0.0
    k = 3.0
    while True:
        add = term / k
        total += add
        if abs(add) <= 1e-17 * abs(total):
            break
        term *= s2
        k += 2.0
    return 2.0 * total - s * u


def _log_gamma_prefactor(a, z):
    """``ln(z**a exp(-z) / Gamma(a))``, accurate for large a near z = a too."""
    if a < 10.0:
        return a * math.log(z) - z - math.lgamma(a)
    # a ln z - z - ln Gamma(a) = a (ln(z/a) - (z/a - 1)) + ln(a / (2 pi)) / 2 - mu(a)
    u = (z - a) / a
    if abs(u) <= 0.5:
        core = a * _log1pmx(u)
    elif u > -0.9:
        core = a * (math.log1p(u) - u)
    else:  # z < a / 10: little cancellation, and z / a may underflow
        core = a * (math.log(z) - math.log(a)) - (z - a)
    return core + 0.5 * math.log(a) - _LN_SQRT_2PI - _stirling_correction(a)


def _gamma_q(a, z, log=False):
    """Regularized upper incomplete gamma function ``Q(a, z)`` for a > 0, z > 0.

    The series of ``P = 1 - Q`` for ``z < a + 1``, the Legendre continued
    fraction (modified Lentz) otherwise [5]_ (sec. 6.2). With ``log=True``
    returns ``ln Q``, which never underflows.
    """
    lpre = _log_gamma_prefactor(a, z)
    if z < a + 1.0:
        # P = z**a e**-z / Gamma(a + 1) * sum_n z**n / ((a+1) ... (a+n))
        ap = a
        term = 1.0 / a
        total = term
        for _ in range(_max_iter(a)):
            ap += 1.0
            term *= z / ap
            total += term
            if term < total * 1e-17:
                break
        else:
            raise ArithmeticError(f"incomplete gamma series did not converge (a={a!r}, z={z!r})")
        p = math.exp(lpre) * total if lpre > -745.0 else 0.0
        return math.log1p(-p) if log else 1.0 - p
    # Q = prefactor / (z+1-a - 1(1-a) / (z+3-a - 2(2-a) / (z+5-a - ...)))
    b = z + 1.0 - a
    c = 1.0 / _FPMIN
    d = 1.0 / b
    h = d
    for i in range(1, _max_iter(a)):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        if abs(d) < _FPMIN:
            d = _FPMIN
        c = b + an / c
        if abs(c) < _FPMIN:
            c = _FPMIN
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) <= _CF_EPS:
            break
    else:
        raise ArithmeticError(f"incomplete gamma fraction did not converge (a={a!r}, z={z!r})")
    lq = lpre + math.log(h)
    if log:
        return lq
    return math.exp(lq) if lq > -745.2 else 0.0


def _max_iter(a):
    """Iteration cap for the series and fractions: their worst case grows as sqrt(a)."""
    return 1000 + int(60.0 * math.sqrt(a))


# ----------------------------------------------------------------- chi-square

def chi2_sf(x, df):
    """Survival function (upper tail) of the chi-square distribution.

    ``P(X > x) = Q(df/2, x/2)``, the regularized upper incomplete gamma
    function, by its power series (``x/2 < df/2 + 1``, as ``1 - P``) or
    its continued fraction (otherwise) [5]_. The prefactor
    ``z**a exp(-z) / Gamma(a)`` comes from Stirling's series and
    ``log1p(u) - u`` rather than from differences of large logarithms, so
    large `df` keep their accuracy: against 40-digit references the
    relative error is below 2e-13 for `df` in [1, 1e5] and `x` in
    [0, 10 df + 100] (about 1e-16 times ``|ln P(X > x)|`` in the far tail).
    For `df` well below 1 the subtraction ``1 - P`` costs digits (about
    2e-14 / df near ``x = 1``). The cost grows as ``sqrt(df)`` near the
    mode: about 0.1 ms at ``df = 1e5``, 1 us for small `df`.

    Parameters
    ----------
    x : float
        Value of the statistic; ``x <= 0`` gives 1.0 and ``inf`` gives 0.0.
    df : float
        Degrees of freedom, finite and > 0 (need not be an integer).

    Returns
    -------
    float
        Upper-tail probability; NaN if `x` or `df` is NaN. Values below
        about 1e-308 lose precision as subnormals or underflow to 0.0.

    Raises
    ------
    ValueError
        If `df` is not finite and > 0.
    """
    x = _real(x, "x")
    df = _real(df, "df")
    if df <= 0 or df == math.inf:
        raise ValueError(f"df must be finite and > 0, got {df!r}")
    if math.isnan(x) or math.isnan(df):
        return math.nan
    if x <= 0.0:
        return 1.0
    if x == math.inf:
        return 0.0
    a, z = 0.5 * df, 0.5 * x
    if z < 1e-300:  # Q = 1 - z**a / Gamma(a + 1) + O(z), and z may underflow
        return -math.expm1(a * (math.log(x) - math.log(2.0)) - math.lgamma(a + 1.0))
    return _gamma_q(a, z)


# ------------------------------------------------------------------ Student t

def _beta_cf(a, b, x):
    """Continued fraction of ``I_x(a, b)`` (A&S 26.5.8) by the modified Lentz method.

    ``I_x(a, b) = x**a (1-x)**b / (a B(a, b)) * _beta_cf(a, b, x)``;
    converges quickly for ``x < (a + 1) / (a + b + 2)``.
    """
    qab = a + b
    qap = a + 1.0
    qam = a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    if abs(d) < _FPMIN:
        d = _FPMIN
    d = 1.0 / d
    h = d
    for m in range(1, _max_iter(max(a, b))):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        if abs(d) < _FPMIN:
            d = _FPMIN
        c = 1.0 + aa / c
        if abs(c) < _FPMIN:
            c = _FPMIN
        d = 1.0 / d
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        if abs(d) < _FPMIN:
            d = _FPMIN
        c = 1.0 + aa / c
        if abs(c) < _FPMIN:
            c = _FPMIN
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) <= _CF_EPS:
            return h
    raise ArithmeticError(f"incomplete beta fraction did not converge (a={a!r}, b={b!r}, x={x!r})")


def _bgrat_coefficients(b, n):
    """DiDonato and Morris's ``p_n`` of eq. 9.3 for the BGRAT expansion."""
    fact = [1.0 / math.factorial(2 * m + 1) for m in range(n)]
    p = [1.0]
    for k in range(1, n):
        s = sum((m * b - k) * p[k - m] * fact[m] for m in range(1, k))
        p.append((b - 1.0) * fact[k] + s / k)
    return tuple(p)


_BGRAT_P = _bgrat_coefficients(0.5, 30)


def _ln_ibeta_large_a_half(a, ln_y):
    """``ln I_y(a, 1/2)`` for a > 15 by DiDonato and Morris's BGRAT expansion.

    Eqs. 9-9.6 of [6]_ with b = 1/2: with ``T = a - 1/4`` and
    ``u = -T ln y``, ``I_y(a, b) = Gamma(a+b) / (Gamma(a) T**b) * h *
    sum_n p_n J_n`` where ``h = u**b exp(-u) / Gamma(b)``, ``J_0 = Q(b, u) /
    h`` and ``J_n`` follows from ``J_(n-1)`` by a two-term recurrence.
    """
    t = a - 0.25
    u = -t * ln_y
    ln_h = 0.5 * math.log(u) - u - _LN_SQRT_PI
    j = math.exp(_gamma_q(0.5, u, log=True) - ln_h)
    total = j
    lx2 = 0.25 * ln_y * ln_y
    lxp = 1.0
    t4 = 4.0 * t * t
    b2n = 0.5
    for pn in _BGRAT_P[1:]:
        j = (b2n * (b2n + 1.0) * j + (u + b2n + 1.0) * lxp) / t4
        lxp *= lx2
        b2n += 2.0
        term = pn * j
        total += term
        if abs(term) <= 1e-17 * total:
            break
    ln_m = _lgamma_half_ratio_tail(a) - 0.5 * math.log1p(-0.25 / a)
    return ln_m + ln_h + math.log(total)


def _t_tails(u, df, ln_df, lbeta, t2=None):
    """Tail or central probability of Student's t at ``t = exp(u)``.

    Returns ``(tail, ln_v, ln_w, x)``: if ``tail``, ``ln_v = ln S`` with
    ``S = P(T > t)``, else ``ln_v = ln C`` with ``C = P(0 < T < t) = 1/2 - S``;
    whichever of the two the method computes directly, to a relative
    accuracy of a few units in the last place (the other one, ``1/2`` minus
    it, can lose digits). ``w = t f(t)`` with ``f`` the density,
    ``x = t**2 / (df + t**2)``, and ``lbeta`` is ``ln B(df/2, 1/2)``. Working
    with ``u = ln t`` keeps ``t**2`` from overflowing in the far tails of
    small ``df``; ``t2``, if given, is ``t**2`` as a finite positive float,
    which is more accurate than ``exp(2 u)``.
    """
    lr = ln_df - (2.0 * u if t2 is None else math.log(t2))  # ln(df / t**2)
    if lr > 0.0:
        ir = math.exp(-lr) if t2 is None else t2 / df  # t**2 / df
        l1 = math.log1p(ir)
        ln_y, ln_x = -l1, -lr - l1
        x, y = ir / (1.0 + ir), 1.0 / (1.0 + ir)
    else:
        r = math.exp(lr) if t2 is None else df / t2
        l1 = math.log1p(r)
        ln_y, ln_x = lr - l1, -l1
        x, y = 1.0 / (1.0 + r), r / (1.0 + r)
    a = 0.5 * df
    ln_w = a * ln_y + 0.5 * ln_x - lbeta  # = ln(x**(1/2) y**a / B(a, 1/2))
    if x < 1.5 / (a + 2.5):
        # centre: C = I_x(1/2, a) / 2
        return False, ln_w + math.log(_beta_cf(0.5, a, x)), ln_w, x
    if a > 15.0 and x < 0.29:
        # large df, moderate tail: the fraction in y close to 1 would lose
        # about log10(1/x) digits, so use the BGRAT expansion instead
        return True, math.log(0.5) + _ln_ibeta_large_a_half(a, ln_y), ln_w, x
    # tail: S = I_y(a, 1/2) / 2
    return True, ln_w + math.log(_beta_cf(a, 0.5, y) / df), ln_w, x


def t_cdf(x, df):
    """Cumulative distribution function of Student's t distribution.

    ``P(T <= x)`` from the regularized incomplete beta function,
    ``P(|T| > |x|) = I_{df/(df+x^2)}(df/2, 1/2)`` [1]_ (eq. 26.7.1), by its
    continued fraction (modified Lentz, [2]_, [3]_) or, for ``df > 30`` in
    the moderate tail, by the BGRAT asymptotic expansion [4]_. Both tails
    are accurate in relative terms: about 1e-14, and up to about 3e-13 in
    far tails (probabilities below 1e-150), where the probability is that
    sensitive to rounding in ``x**2``.

    Parameters
    ----------
    x : float
        Value of the statistic (``+-inf`` allowed).
    df : float
        Degrees of freedom, > 0; need not be an integer, ``inf`` gives the
        normal distribution.

    Returns
    -------
    float
        ``P(T <= x)``; NaN if `x` or `df` is NaN.

    Raises
    ------
    ValueError
        If `df` is not > 0.
    """
    x = _real(x, "x")
    df = _real(df, "df")
    _check_df(df)
    if math.isnan(x) or math.isnan(df):
        return math.nan
    if df > _DF_NORMAL:
        return 0.5 * math.erfc(-x / math.sqrt(2.0))
    if x == 0.0:
        return 0.5
    if math.isinf(x):
        return 1.0 if x > 0 else 0.0
    t2 = x * x
    t2 = t2 if 0.0 < t2 < math.inf else None
    tail, ln_v, _, _ = _t_tails(math.log(abs(x)), df, math.log(df), _lbeta_half(0.5 * df), t2)
    v = math.exp(ln_v)  # P(T > |x|) if tail, else P(0 < T < |x|)
    if x < 0.0:
        return v if tail else 0.5 - v
    return 1.0 - v if tail else 0.5 + v


def _hill_start(p2, df):
    """Hill's (1970) approximation to ln t with ``P(|T| > t) = p2``, for df >= 1."""
    a = 1.0 / (df - 0.5)
    b = 48.0 / (a * a)
    c = ((20700.0 * a / b - 98.0) * a - 16.0) * a + 96.36
    d = ((94.5 / (b + c) - 3.0) / b + 1.0) * math.sqrt(a * math.pi / 2.0) * df
    ln_y = (2.0 / df) * (math.log(d) + math.log(p2))
    if ln_y > math.log(0.05 + a):
        # asymptotic inverse expansion about the normal quantile
        z = _normal_ppf(0.5 * p2)
        y = z * z
        if df < 5.0:
            c += 0.3 * (df - 4.5) * (z + 0.6)
        c = (((0.05 * d * z - 5.0) * z - 7.0) * z - 2.0) * z + b + c
        y = (((((0.4 * y + 6.3) * y + 36.0) * y + 94.5) / c - y - 3.0) / b + 1.0) * z
        y = math.expm1(a * y * y)
        return 0.5 * (math.log(df) + math.log(y))
    if ln_y < -30.0:  # far tail: t**2 / df ~ 1 / y
        return 0.5 * (math.log(df) - ln_y)
    y = math.exp(ln_y)
    y = (((1.0 / (((df + 6.0) / (df * y) - 0.089 * d - 0.822) * (df + 2.0) * 3.0)
           + 0.5 / (df + 4.0)) * y - 1.0) * (df + 1.0) / (df + 2.0) + 1.0 / y)
    return 0.5 * (math.log(df) + math.log(y))


def _t_isf(p, df):
    """``t > 0`` with ``P(T > t) = p`` for 0 < p < 1/2 (general df)."""
    ln_df = math.log(df)
    lbeta = _lbeta_half(0.5 * df)
    # Solve ln S(t) = ln p where S is computed directly (the tail) and
    # ln C(t) = ln(1/2 - p) where C is (the centre): both sides are accurate
    # and both are close to linear in u = ln t.
    ln_p = math.log(p)
    ln_c = math.log(0.5 - p)  # exact for p >= 1/4, within 1/4 ulp otherwise
    if df >= 1.0:
        u = _hill_start(2.0 * p, df)
    elif p < 0.25:  # S ~ w / df with w ~ (df / t**2)**(df/2) / B(df/2, 1/2)
        u = (0.5 * df * ln_df - lbeta - ln_df - ln_p) / df
    else:  # C ~ t f(0), f(0) = 1 / (sqrt(df) B(df/2, 1/2))
        u = ln_c + 0.5 * ln_df + lbeta
    u = min(u, _LN_MAX)
    lo, hi = -math.inf, math.inf  # bracket of the root in u
    for _ in range(200):
        tail, ln_v, ln_w, x = _t_tails(u, df, ln_df, lbeta)
        rho = math.exp(ln_w - ln_v)  # |d ln v / du|
        kappa = 1.0 - (df + 1.0) * x  # d ln w / du = 1 + t f'(t) / f(t)
        if tail:  # g = ln S - ln p falls with u
            g = ln_v - ln_p
            g1, g2 = -rho, -rho * kappa - rho * rho
            below = g > 0.0
        else:  # g = ln C - ln(1/2 - p) rises with u
            g = ln_v - ln_c
            g1, g2 = rho, rho * kappa - rho * rho
            below = g < 0.0
        if g == 0.0:
            break
        if below:
            if u >= _LN_MAX:  # the quantile exceeds the largest float
                return math.inf
            lo = u
        else:
            hi = u
        step = -g / g1  # Newton
        halley = 1.0 + 0.5 * step * g2 / g1
        if 0.5 < halley < 2.0:
            step /= halley
        # converged: the error left is of order step**2, or the step is down
        # to the rounding noise of g (1e-15 or so) over the slope
        if abs(step) <= 1e-12 + 1e-15 / rho:
            u += step
            break
        new = min(u + max(-10.0, min(10.0, step)), _LN_MAX)
        if not lo < new < hi and math.isfinite(lo) and math.isfinite(hi):
            new = 0.5 * (lo + hi)  # safeguard: bisect the bracket
        if new == u:  # the bracket is down to one unit in the last place
            break
        u = new
    else:  # pragma: no cover - the iteration converges in a few steps
        raise ArithmeticError(f"t quantile iteration did not converge (p={p!r}, df={df!r})")
    return math.exp(u) if u < _LN_MAX else math.inf


def t_ppf(q, df):
    """Quantile (inverse CDF) of Student's t distribution.

    Halley's method on ``ln P(T > t)`` (or ``ln P(0 < T < t)`` near the
    median) against ``ln t``, with the probabilities of :func:`t_cdf` and
    a bisection safeguard, from Hill's approximation [1]_; closed forms for
    ``df`` 1 (Cauchy) and 2; the normal quantile [2]_ for ``df = inf``.
    Relative error below 1e-14 against 40-digit references for ``df`` from
    0.5 to 1e6 and ``q`` from 1e-6 to 1 - 1e-6 (including next to the
    median, where ``scipy.stats.t.ppf`` loses digits for small integer
    ``df``); a call takes 5-20 us.

    Parameters
    ----------
    q : float
        Probability, in (0, 1).
    df : float
        Degrees of freedom, > 0; need not be an integer (e.g. a
        Welch-Satterthwaite value); ``inf`` gives the normal quantile.

    Returns
    -------
    float
        ``t`` with ``P(T <= t) = q``; NaN if `q` or `df` is NaN; ``+-inf``
        where the quantile exceeds the largest float (tiny ``df`` and
        ``q``).

    Raises
    ------
    ValueError
        If `q` is not in (0, 1) or `df` is not > 0.
    """
    q = _real(q, "q")
    df = _real(df, "df")
    if not 0.0 < q < 1.0 and not math.isnan(q):
        raise ValueError(f"q must be in (0, 1), got {q!r}")
    _check_df(df)
    if math.isnan(q) or math.isnan(df):
        return math.nan
    if q == 0.5:
        return 0.0
    if df > _DF_NORMAL:
        return _normal_ppf(q)
    p = q if q < 0.5 else 1.0 - q  # upper-tail probability of |t|; 1 - q is exact
    if df == 1.0:  # Cauchy: t = tan(pi (1/2 - p)) = 1 / tan(pi p)
        t = 1.0 / math.tan(math.pi * p) if p < 0.25 else math.tan(math.pi * (0.5 - p))
    elif df == 2.0:  # P(T > t) = (1 - t / sqrt(2 + t**2)) / 2
        t = (1.0 - 2.0 * p) / math.sqrt(2.0 * p * (1.0 - p))
    else:
        t = _t_isf(p, df)
    return -t if q < 0.5 else t
