"""Docs that cannot drift (issue 17, part): the scene-key reference is generated from the
field declarations the validator uses, and every relative link of the README and the docs
pages resolves. Also the one exception base class of the library."""

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

import jaxslosh
from jaxslosh.scene import reference_markdown
from jaxslosh.scene.schema import _SECTIONS

ROOT = Path(__file__).parents[1]
PAGE = ROOT / "docs" / "scenes.md"


def test_committed_reference_is_the_generated_one():
    assert PAGE.read_text() == reference_markdown(), \
        "docs/scenes.md is stale: run `jaxslosh docs` and commit it"


def test_reference_has_every_declared_key_with_its_doc():
    page = reference_markdown()
    rows = [ln for ln in page.splitlines() if ln.startswith("| `")]
    for sec, cls in _SECTIONS.items():
        for f in dataclasses.fields(cls):
            row = next((r for r in rows if r.startswith(f"| `{sec}.{f.name}` |")), None)
            assert row is not None, f"{sec}.{f.name}"
            assert f.metadata["doc"].replace("|", "\\|") in row, f"{sec}.{f.name}"
            # five cells: no bare '|' inside a cell (pitch.center's "bottom" | "surface")
            assert len(re.split(r"(?<!\\)\|", row)) == 7, row


def test_docs_command_checks_and_writes(tmp_path):
    stale = tmp_path / "scenes.md"
    stale.write_text(PAGE.read_text().replace("inner length l", "inner length"))
    cmd = [sys.executable, "-m", "jaxslosh", "docs", "--out", str(stale)]
    check = subprocess.run([*cmd, "--check"], capture_output=True, text=True, timeout=120)
    assert check.returncode == 1 and "differs" in check.stderr
    assert subprocess.run(cmd, capture_output=True, text=True, timeout=120).returncode == 0
    assert stale.read_text() == reference_markdown()
    check = subprocess.run([*cmd, "--check"], capture_output=True, text=True, timeout=120)
    assert check.returncode == 0, check.stderr


@pytest.mark.parametrize("page", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))],
                         ids=lambda p: p.name)
def test_relative_links_resolve(page):
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text())
    local = [x for x in links if not re.match(r"[a-z]+://", x)]
    missing = [x for x in local if not (page.parent / x).exists()]
    assert not missing, missing


def test_one_exception_base_class():
    from jaxslosh.studies.calibration import CalibrationError

    for error, builtin in ((jaxslosh.SceneError, ValueError), (CalibrationError, ValueError),
                           (jaxslosh.RecordError, ValueError),
                           (jaxslosh.SimulationError, RuntimeError),
                           (jaxslosh.SweepError, RuntimeError)):
        assert issubclass(error, jaxslosh.JaxsloshError) and issubclass(error, builtin)
    with pytest.raises(jaxslosh.JaxsloshError, match="tank.length"):
        jaxslosh.scene_from_dict({"tank": {"length": -1.0, "height": 1.0},
                                  "fluid": {"depth": 0.5}, "numerics": {"dx": 0.05},
                                  "run": {"duration": 1.0}})


def test_site_builds_strict_with_every_page(tmp_path):
    """mkdocs build --strict fails on a broken link, a page missing from docs/ or a docstring
    mkdocstrings cannot render; every page of the nav is built."""
    import yaml

    site = tmp_path / "site"
    env = {**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(site)], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]
    pages = [next(iter(item.values())) for item in nav]
    for page in pages:
        built = site / ("index.html" if page == "index.md" else page[:-3] + "/index.html")
        assert built.is_file(), page
    assert "Continue the SPH run or the sweep" in (site / "api" / "index.html").read_text()
