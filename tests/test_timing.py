"""The process timer reports what the processes did (no assertion on wall-clock speed)."""

import subprocess
import sys

import pytest

from estimator.bench import timing


def test_peak_memory_of_a_child_is_its_own():
    small = [sys.executable, "-c", "pass"]
    big = [sys.executable, "-c", "import numpy as np; a = np.ones(40_000_000); a.sum()"]  # 305 MiB
    _, rss_small = timing.run_process(small)
    _, rss_big = timing.run_process(big)
    assert rss_big > 300 and rss_small < 100


def test_a_failing_process_raises():
    with pytest.raises(subprocess.CalledProcessError):
        timing.run_process([sys.executable, "-c", "raise SystemExit(3)"])


def test_interleaved_rows_compare_like_with_like():
    quick = [sys.executable, "-c", "pass"]
    rows = timing.interleaved({"same": quick}, quick, repeats=2)
    (row,) = rows
    assert row["what"] == "same" and row["seconds"] > 0 and row["bare_seconds"] > 0
    # a command against itself: the pairwise ratio is near 1 whatever the machine's load
    assert 0.3 < row["relative_to_bare_decode"] < 3.0


def test_cpu_time_counts_the_work_not_the_waiting():
    """A child that sleeps 0.3 s waits without working; one that spins works."""
    sleep = [sys.executable, "-c", "import time; time.sleep(0.3)"]
    spin = [sys.executable, "-c",
            "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.3: pass"]
    wall_s, _, cpu_s = timing.run_process_usage(sleep)
    wall_b, _, cpu_b = timing.run_process_usage(spin)
    assert wall_s >= 0.3 and cpu_s < 0.25
    assert cpu_b >= 0.3 and wall_b >= cpu_b * 0.9
    rows = timing.interleaved({"spin": spin}, sleep, repeats=1)
    assert rows[0]["cpu_relative_to_bare_decode"] > 1.2


def test_series_times_every_photo_against_every_decode():
    from estimator.bench.timing import in_process_series
    seen, decoded = [], []
    row = in_process_series(["a", "b", "c"], lambda ps: seen.append(list(ps)), decoded.append,
                            repeats=2)
    assert seen == [["a"], ["a", "b", "c"], ["a", "b", "c"]]  # a warm-up, then whole series
    assert decoded == ["a", "a", "b", "c", "a", "b", "c"]
    assert row["photos"] == 3 and row["series_relative"] > 0


def test_the_loop_bench_leaves_its_folder_as_it_found_it(tmp_path):
    from estimator.bench.processes import loop_row
    (tmp_path / "mine.txt").write_text("keep")
    row = loop_row(tmp_path, 0.05, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]
    assert row["photos"] == 3 and row["series_relative"] > 0 and row["relative"] > 0
