"""Speed and accuracy: sweeps over synthetic scenes and methods, whole processes timed
against a bare decode process, the error by band, lens and penumbra benches."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "sweeps": ["run_bench", "bench_outputs", "BENCH_FILES"],
    "timing": ["interleaved", "in_process_series", "bare_decode_command", "sunangle_command"],
})
