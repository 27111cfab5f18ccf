"""Many photos: resumable results files, the local worker pool or a Dask cluster, the
combined estimate and the series figure's data."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "run": ["measure_many", "run_batch", "BatchOptions", "find_photos"],
    "results": ["read_results"],
    "summary": ["combine", "Combined", "BatchSummary"],
})
