"""`python -m estimator` and the `sunangle` command.

One photo at a time needs no BLAS thread pool: the only BLAS work is a tiny
least-squares fit, and starting OpenBLAS's threads costs ~40 ms of every run.
The variable must be set before numpy is imported, so it is set here, in the
command's entry module, and not for library users. The entry module also starts
the photo's decode early (:mod:`estimator.io.prefetch`).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    import sys

    from .io import prefetch
    from .io.atomic import quiet_native_stderr

    quiet_native_stderr()  # before the prefetch: LibRaw's own prints go to the sink
    # the photo's LibRaw unpack runs while the package loads (see estimator.io.prefetch)
    prefetch.start_from_argv(sys.argv[1:])
    from .cli.command import run  # noqa: E402  (after the thread setting, on purpose)
except KeyboardInterrupt:  # Ctrl-C during the imports: one line, as everywhere else
    print("sunangle: interrupted", file=sys.stderr)
    raise SystemExit(130) from None

if __name__ == "__main__":
    run()
