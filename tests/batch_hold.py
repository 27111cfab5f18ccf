"""Run ``sunangle`` with one photo held mid-batch: ``python tests/batch_hold.py HOLD NAME ARGS...``.

The photo whose file name is NAME waits in its measurement while the file HOLD exists
(a test removes it to let the batch go on), so a test can act on a batch that has
written its first rows: interrupt it, start a second run beside it. The hold is in
``measure_photo``, which forked workers inherit (``sunangle batch`` forks them).
"""

import os
import sys
import time

from estimator.batch import run
from estimator.cli.command import main

_real = run.measure_photo


def _held(path, **kw):
    hold, name = sys.argv[1], sys.argv[2]
    if os.path.basename(path) == name:
        while os.path.exists(hold):
            time.sleep(0.02)
    return _real(path, **kw)


if __name__ == "__main__":
    run.measure_photo = _held
    sys.exit(main(sys.argv[3:]))
