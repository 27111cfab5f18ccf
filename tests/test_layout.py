"""The package's shape: no import cycles, no reads of other modules' private names,
lazy imports only of heavy or optional libraries, and a method registry that is the
one place a method is named."""

import ast
import io
import math
from pathlib import Path

import pytest

from estimator.cli.command import main
from estimator.measure import estimators

PKG = Path(__file__).resolve().parents[1] / "estimator"
#: Libraries a function may import lazily: heavy to import, or optional extras.
LAZY_OK = {"matplotlib", "skimage", "OpenImageIO", "pvlib", "pandas", "scipy", "rawpy",
           "tifffile", "pidng", "colour", "exiv2", "lensfunpy", "dask", "distributed", "pyarrow",
           "tqdm",
           # the standard library's slowest for a command that writes no file (~4.5 ms)
           "tempfile", "shutil"}


#: Package modules of optional features (the penumbra geometry, vignetting, exiv2 metadata, an
#: occluder geometry's sky fractions and footprint mode): ~20 ms a plain measurement does not need.
LAZY_FEATURES = {"penumbra.geometry", "lens.vignetting", "io.exif", "io.dng_opcodes", "scene.fractions",
                 "scene.footprint"}


def _name(path):
    """Dotted name of a module inside the package ("io" for io/__init__.py, "" for the top)."""
    parts = list(path.relative_to(PKG).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _paths():
    return {_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _modules():
    return {name: ast.parse(p.read_text(), str(p)) for name, p in _paths().items()}


def _package_of(module):
    return module if (PKG / module.replace(".", "/")).is_dir() else module.rpartition(".")[0]


def _targets(node, module):
    """(dotted target, imported name) of one import statement of `module` inside the package."""
    if isinstance(node, ast.ImportFrom) and node.level:
        here = [p for p in _package_of(module).split(".") if p]
        base = here[:len(here) - (node.level - 1)] + ([node.module] if node.module else [])
    elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("estimator"):
        base = node.module.split(".")[1:]
    else:
        return []
    return [(".".join(base), a.name) for a in node.names]


def _package_imports(node, module, modules):
    """Package modules imported by one import statement of `module`."""
    out = []
    for base, name in _targets(node, module):
        sub = f"{base}.{name}" if base else name
        out.append(sub if sub in modules else base)
    return [m for m in out if m in modules and m != module]


def _graph():
    modules = _modules()
    graph, nested = {}, []
    for name, tree in modules.items():
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                deps.update(d for d in _package_imports(node, name, modules) if d != "")
        graph[name] = deps
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)):
                        nested.append((name, fn.name, node))
    return graph, nested


def _subpackage(module):
    return module.split(".")[0] if "." in module or (PKG / module).is_dir() else ""


def test_no_import_cycle_between_subpackages():
    """The subpackages form layers (docs/architecture.md draws them); top-level modules aside."""
    graph, _ = _graph()
    sub = {}
    for m, deps in graph.items():
        for d in deps:
            a, b = _subpackage(m), _subpackage(d)
            if a and b and a != b:
                sub.setdefault(a, set()).add(b)

    def reach(a, seen):
        for b in sub.get(a, ()):
            if b not in seen:
                seen.add(b)
                reach(b, seen)
        return seen
    cyclic = sorted(a for a in sub if a in reach(a, set()))
    assert not cyclic, {a: sorted(sub[a]) for a in cyclic}


def test_private_names_stay_inside_their_subpackage():
    """A name starting with _ (a module or a function) is imported only within its subpackage
    (the top level's private modules, such as _lazy, serve every subpackage)."""
    modules = _modules()
    bad = []
    for name, tree in modules.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                for base, imported in _targets(node, name):
                    target = f"{base}.{imported}" if f"{base}.{imported}" in modules else base
                    private = (imported.startswith("_") and not imported.startswith("__")) or any(
                        p.startswith("_") and p != "__init__" for p in target.split("."))
                    shared = _subpackage(target) == "" and not imported.startswith("_")  # e.g. _lazy
                    if private and not shared and _subpackage(target) != _subpackage(name):
                        bad.append(f"{name}: {imported} from {target or 'estimator'}")
    assert not bad, bad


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
            targets = _package_imports(node, module, _paths())
            if not module.startswith("cli.") and not set(targets) <= LAZY_FEATURES:
                bad.append(f"{module}.{fn}: from {'.' * node.level}{node.module or ''} import ...")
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
        lines = len(_paths()[name].read_text().splitlines())
        assert lines <= 650, f"{name} has {lines} lines"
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
    import json

    from estimator.sample import sample_path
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
                    "estimator.synth", "estimator.report", "estimator.penumbra", "estimator.lens",
                    "estimator.io.exif", "estimator.io.dng_opcodes", "estimator.scene.fractions",
                    "estimator.scene.footprint", "estimator.scene.occluders", "estimator.picker",
                    "pvlib", "colour")


@pytest.mark.parametrize("regions, also_not", [(["--regions", "textbook.json"], ("numpy.ma", "tifffile")),
                                               (["--auto"], ())], ids=["rectangles", "auto"])
def test_a_measure_process_imports_only_what_measuring_needs(regions, also_not):
    import subprocess
    import sys
    sample = Path(__file__).resolve().parents[1] / "sample_data"
    code = ("import io, sys; from estimator.cli.command import main; "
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
