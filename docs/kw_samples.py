"""Draw docs/kw_samples.png: the K-Omega picture of the three bundled samples (README).

    python docs/kw_samples.py        # about 3 s; needs matplotlib
"""

from pathlib import Path

from estimator.pipeline import measure_photo
from estimator.report import save_figure
from estimator.report import kw_figure
from estimator.sample import sample_path

results = [measure_photo(sample_path(f"{n}.dng"), regions_file=sample_path(f"{n}.json"))
           for n in ("textbook", "realsun", "hard")]
save_figure(kw_figure(results), Path(__file__).with_name("kw_samples.png"), force=True, dpi=72)
