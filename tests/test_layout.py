"""The package's shape: no import cycles, no reads of other modules' private names,
lazy imports only of heavy or optional libraries, and a method registry that is the
one place a method is named."""

import ast
import io
import math
from pathlib import Path

import pytest

from estimator import estimators
from estimator.cli import main

PKG = Path(__file__).resolve().parents[1] / "estimator"
#: Libraries a function may import lazily: heavy to import, or optional extras.
LAZY_OK = {"matplotlib", "skimage", "OpenImageIO", "pvlib", "pandas", "scipy", "rawpy",
           "tifffile", "pidng", "colour", "exiv2", "lensfunpy", "dask", "distributed", "pyarrow",
           "tqdm",
           # the standard library's slowest for a command that writes no file (~4.5 ms)
           "tempfile", "shutil"}


#: Package modules of optional features (the penumbra geometry, vignetting, exiv2 metadata):
#: ~11 ms of imports a plain measurement does not need.
LAZY_FEATURES = {"geometry", "vignetting", "exif"}


def _modules():
    return {p.stem: ast.parse(p.read_text(), str(p)) for p in PKG.glob("*.py")}


def _package_imports(node, module):
    """Package modules imported by one import statement of `module`."""
    if isinstance(node, ast.ImportFrom) and node.level == 1:
        if node.module:
            return [node.module.split(".")[0]]
        return [a.name for a in node.names]  # from . import x
    if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("estimator."):
        return [node.module.split(".")[1]]
    return []


def _graph():
    graph, nested = {}, []
    for name, tree in _modules().items():
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(d for d in _package_imports(node, name) if d != "__version__")
        graph[name] = deps
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)):
                        nested.append((name, fn.name, node))
    return graph, nested


def test_no_import_cycles_counting_function_level_imports():
    graph, _ = _graph()
    state = {}

    def visit(n, stack):
        state[n] = "open"
        for d in sorted(graph.get(n, ())):
            if d not in graph:
                continue
            if state.get(d) == "open":
                pytest.fail("import cycle: " + " -> ".join(stack + [n, d]))
            if d not in state:
                visit(d, stack + [n])
        state[n] = "done"

    for n in sorted(graph):
        if n not in state:
            visit(n, [])


def test_function_level_imports_are_only_lazy_heavy_libraries():
    """Only heavy or optional libraries, and in cli the sub-commands' own modules."""
    _, nested = _graph()
    bad = []
    for module, fn, node in nested:
        if isinstance(node, ast.ImportFrom) and node.level:
            # the command line loads a sub-command's module only when that command runs;
            # optional features' modules load when the feature is asked for
            if module != "cli" and (node.module or "") not in LAZY_FEATURES:
                bad.append(f"{module}.{fn}: from .{node.module or ''} import ...")
            continue
        names = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
        bad += [f"{module}.{fn}: import {n}" for n in names if n.split(".")[0] not in LAZY_OK]
    assert not bad, bad


def test_no_module_reads_another_modules_private_attributes():
    bad = []
    for name, tree in _modules().items():
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")
                    and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
                    # the standard library's documented exit without teardown
                    and not (isinstance(node.value, ast.Name) and node.value.id == "os"
                             and node.attr == "_exit")):
                bad.append(f"{name}: .{node.attr} (line {node.lineno})")
    assert not bad, bad


def test_modules_and_functions_stay_readable():
    for name, tree in _modules().items():
        lines = len((PKG / f"{name}.py").read_text().splitlines())
        assert lines <= 650, f"{name}.py has {lines} lines"
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = fn.end_lineno - fn.lineno + 1
                assert n <= 90, f"{name}.{fn.name} has {n} lines"


def test_a_registered_method_reaches_measure_and_the_cli(monkeypatch):
    """Adding a method is one registry entry: `measure` and `--help` see it."""
    def lit_over_shadow_of_green(inp):
        g = inp.image.channel_names.index("G")
        ls, ss = inp.lit_stats, inp.shadow_stats
        lm, sm = ls.sums[g].sum() / ls.counts[g].sum(), ss.sums[g].sum() / ss.counts[g].sum()
        ch = estimators.ChannelEstimate(g, math.log(lm / sm), 1e-8, 100, lm, sm)
        return estimators.Estimate(ch.log_ratio, ch.var, ch.dof, (ch,))

    monkeypatch.setitem(estimators.METHODS, "green_mean",
                        estimators.Estimator(lit_over_shadow_of_green, "toy: G channel only"))
    out = io.StringIO()
    with pytest.raises(SystemExit):
        main(["measure", "--help"], out=out)
    from estimator.sample import sample_path
    import json
    assert main(["measure", sample_path("textbook.dng"), "--regions",
                 sample_path("textbook.json"), "--method", "green_mean", "--json"], out=out) == 0
    d = json.loads(out.getvalue().splitlines()[-1])
    assert d["method"] == "green_mean" and d["ratio"] == pytest.approx(5.0, rel=1e-3)


def test_help_lists_every_registered_method(capsys, monkeypatch):
    monkeypatch.setitem(estimators.METHODS, "toy_method",
                        estimators.Estimator(estimators.estimate_mean, "a toy for the test"))
    with pytest.raises(SystemExit):
        main(["measure", "--help"])
    text = capsys.readouterr().out
    assert "toy_method" in text and "a toy for the test" in text
    assert all(name in text for name in estimators.METHODS)


# a measure process must not pay for what it does not use (issue 13: imports were 4.5x)
# (multiprocessing is not listed: rawpy loads it)
_NOT_FOR_MEASURE = ("scipy", "skimage", "matplotlib", "estimator.batch", "estimator.bench",
                    "estimator.synth", "estimator.report", "estimator.geometry",
                    "estimator.penumbra", "estimator.vignetting", "estimator.exif", "pvlib",
                    "colour")


@pytest.mark.parametrize("regions, also_not", [(["--regions", "textbook.json"], ("numpy.ma", "tifffile")),
                                               (["--auto"], ())], ids=["rectangles", "auto"])
def test_a_measure_process_imports_only_what_measuring_needs(regions, also_not):
    import subprocess
    import sys
    sample = Path(__file__).resolve().parents[1] / "sample_data"
    code = ("import io, sys; from estimator.cli import main; "
            f"code = main(['measure', 'textbook.dng', *{regions!r}, '--json'], out=io.StringIO()); "
            "print(code, ' '.join(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=sample, check=True, timeout=120).stdout.split()
    assert out[0] == "0"
    loaded = set(out[1:])
    unwanted = _NOT_FOR_MEASURE + also_not  # numpy.ma: numpy's median; tifffile: 15 ms
    heavy = sorted(m for m in loaded if any(m == h or m.startswith(h + ".") for h in unwanted))
    assert not heavy, heavy
    assert "estimator.pipeline" in loaded  # the check itself sees the package's modules
