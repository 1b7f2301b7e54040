"""The manual in doc/: it builds without a warning, its generated sections are the code's, the
figures it quotes are what the code gives now, and every figure of merit is defined."""
import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import timeouts

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "doc"
FIGURES = DOC / "figures"
PAGES = sorted(p for p in DOC.rglob("*.md") if "_build" not in p.parts and p.parent != FIGURES)

sys.path.insert(0, str(DOC / "_ext"))
import antislip_docs  # noqa: E402


def test_manual_builds_without_warnings(tmp_path):
    if importlib.util.find_spec("sphinx") is None:
        pytest.skip("sphinx is not installed (the docs extra: pip install -e '.[docs]')")
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                           "html", str(DOC), str(tmp_path / "html")], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeouts.BUILD)
    assert done.returncode == 0, done.stderr[-4000:]
    for page in ("index", "reference/contract", "reference/parameters", "reference/cli",
                 "reference/can-frames", "reference/kpis", "results"):
        assert (tmp_path / "html" / f"{page}.html").is_file()
    cli = (tmp_path / "html" / "reference" / "cli.html").read_text(encoding="utf-8")
    for option in ("--strategy", "--external-controller", "--scheduler", "--train-seeds"):
        assert option in cli, f"the command-line reference lacks {option}"


def test_generated_sections_are_the_codes():
    marked = set()
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        marked |= {name for name in antislip_docs.SECTIONS if f"<!-- {name}:begin -->" in text}
        assert antislip_docs.render(text) == text, \
            f"render: python doc/_ext/antislip_docs.py {page.relative_to(ROOT)}"
    assert marked == set(antislip_docs.SECTIONS), "a generated section is on no page"


def test_parameter_reference_has_every_spec():
    from antislip_ros.core import control, scenario

    text = (DOC / "reference" / "parameters.md").read_text(encoding="utf-8")
    for section, specs in scenario.SECTIONS.items():
        for key in specs:
            assert f"`{section}.{key}`" in text
    for name in control.STRATEGIES:
        for key in control.q_specs(name):
            assert f"`control.q.{key}`" in text


def test_every_quoted_figure_is_made():
    values = {k for figure in json.loads((FIGURES / "values.json").read_text("utf-8")).values()
              for k in figure}
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for name in re.findall(r"\{\{\s*(\w+)\s*\}\}", text):
            assert name in values, f"{page.name} quotes {name}; tools/figures.py does not make it"
        for file in re.findall(r"figures/([\w.-]+)", text):
            assert (FIGURES / file).is_file(), f"{page.name} includes figures/{file}"


def test_cheap_figures_are_what_the_code_gives_now(tmp_path):
    """``tools/figures.py --cheap`` into a fresh directory gives the committed files and values."""
    subprocess.run([sys.executable, str(ROOT / "tools" / "figures.py"), "--cheap", "--out",
                    str(tmp_path)], cwd=ROOT, check=True, timeout=timeouts.RUN)
    made = json.loads((tmp_path / "values.json").read_text(encoding="utf-8"))
    committed = json.loads((FIGURES / "values.json").read_text(encoding="utf-8"))
    assert made and {k: committed.get(k) for k in made} == made, "run: make figures"
    files = [p for p in tmp_path.iterdir() if p.name != "values.json"]
    assert files
    for path in files:
        assert path.read_text(encoding="utf-8") == \
            (FIGURES / path.name).read_text(encoding="utf-8"), f"{path.name}: run make figures"


def test_every_figure_of_merit_is_defined():
    out = subprocess.run([sys.executable, "-m", "antislip_ros.cli", "simulate", "--json"],
                         cwd=ROOT, capture_output=True, text=True, check=True,
                         timeout=timeouts.RUN).stdout
    row = json.loads(out.splitlines()[0])
    text = (DOC / "reference" / "kpis.md").read_text(encoding="utf-8")
    keys = set(row) - {"axles"} | {k for axle in row["axles"] for k in axle}
    missing = sorted(k for k in keys if f"`{k}`" not in text)
    assert not missing, f"doc/reference/kpis.md defines no {missing}"
