"""Statistics the measurement and the reports share: the exact median, t and chi-square
distributions without scipy.stats, cluster-robust variances, nearest grid points."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "robust": ["median", "t_quantile", "cluster_var", "blocked_var", "MAD_TO_SD"],
    "distributions": ["t_ppf", "t_cdf", "chi2_sf", "normal_ppf"],
    "nearest": ["nearest_distance", "nearest_within", "grid_distance"],
})
