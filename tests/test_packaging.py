"""What a package index and a citing researcher see: the distribution's name and version,
install hints that name our distribution, and a CITATION.cff valid against the Citation File
Format 1.2.0 schema (tests/data/cff_schema_1.2.0.json, the schema of the CFF project, CC-BY-4.0,
as shipped in cffconvert 2.0.0). The built wheel is installed alone and run by .ci/wheel_check."""

import datetime
import importlib.metadata
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import estimator

ROOT = Path(__file__).resolve().parents[1]


def _strings(node):
    """YAML dates as the ISO strings the schema wants (its own note to implementers)."""
    if isinstance(node, dict):
        return {k: _strings(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_strings(v) for v in node]
    return node.isoformat() if isinstance(node, datetime.date) else node


def test_the_distribution_is_sunangle_and_its_version_is_the_packages():
    dist = importlib.metadata.distribution("sunangle")
    assert dist.version == estimator.__version__
    assert "solid angle of the sun" in dist.metadata["Summary"]
    assert "estimator" in (dist.read_text("top_level.txt") or "estimator").split() or \
        any(str(f).startswith("estimator") for f in dist.files or ())


def test_version_flag_prints_the_distribution_version():
    out = subprocess.run([sys.executable, "-m", "estimator", "--version"], capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == f"sunangle {importlib.metadata.version('sunangle')}"


def test_no_install_hint_names_another_distribution():
    """`pip install "estimator[...]"` would fetch an unrelated project from the package index."""
    files = [p for p in ROOT.rglob("*") if p.suffix in (".py", ".md", ".toml", ".cff")
             and not any(part.startswith(".") or part in ("build", "dist") or "venv" in part
                         for part in p.relative_to(ROOT).parts)]
    bad = [f"{p.relative_to(ROOT)}:{n}" for p in files if p.name != "test_packaging.py"
           for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
           if re.search(r"estimator\[|pip install estimator\b|pip install ['\"]estimator\b", line)]
    assert not bad, bad


def test_citation_file_is_valid_cff():
    yaml = pytest.importorskip("yaml")
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((ROOT / "tests" / "data" / "cff_schema_1.2.0.json").read_text())
    doc = _strings(yaml.safe_load((ROOT / "CITATION.cff").read_text()))
    jsonschema.validate(doc, schema, format_checker=jsonschema.FormatChecker())
    assert doc["version"] == estimator.__version__  # kept in step with the package
    broken = dict(doc, authors="nobody")  # the check itself can fail
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(broken, schema)
