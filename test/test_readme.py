"""The manual's wire-contract page states the handshake the contract defines, and its guide the
absolute topics; the README is a front door whose examples quote what the commands print."""
import re
from pathlib import Path

from msg_defs import contract

ROOT = Path(__file__).resolve().parents[1]
CONTRACT_PAGE = ROOT / "doc" / "reference" / "contract.md"


def test_contract_page_handshake_section_is_the_contracts():
    text = CONTRACT_PAGE.read_text(encoding="utf-8")
    begin, end = "<!-- handshake:begin -->", "<!-- handshake:end -->"
    assert begin in text and end in text
    assert (text.split(begin, 1)[1].split(end, 1)[0].strip()
            == contract.markdown_handshake().strip())


def test_contract_page_is_rendered_from_the_contract_with_every_section():
    text = CONTRACT_PAGE.read_text(encoding="utf-8")
    for name in contract.README_SECTIONS:
        assert f"<!-- {name}:begin -->" in text, f"{CONTRACT_PAGE.name} lacks the {name} section"
    assert contract.render_readme(text) == text, \
        "render: python -m msg_defs.contract doc/reference/contract.md"


def test_run_guide_names_every_absolute_topic_and_no_other():
    text = " ".join((ROOT / "doc" / "guide" / "run.md").read_text(encoding="utf-8").split())
    sentence = text.split("Topic names are relative", 1)[1].split("are absolute.", 1)[0]
    named = set(re.findall(r"`(/[a-z_/]+)`", sentence)) - {contract.ROOT_NAMESPACE}
    assert named == set(contract.ABSOLUTE_TOPICS), sentence


# --- the README as the front door ----------------------------------------------------------------
README = ROOT / "README.md"
OUTPUT_OF = {"simulate": "simulate_all.txt", "run": "simulate_all.txt",
             "campaign": "campaign_summary.txt", "thresholds": "thresholds.txt",
             "optimise": "optimise.txt"}
"""The figure file (doc/figures/) that holds the output of each command the README quotes."""


def _words(text: str) -> str:
    return " ".join(text.split())


def test_readme_is_a_front_door():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    assert "    make test" in text and "    make demo" in text
    for link in re.findall(r"\]\(((?:doc)/[^)#]+)", text):
        assert (ROOT / link).is_file(), f"README.md links to a missing {link}"


def test_readme_examples_quote_what_the_commands_print():
    """Each line of output the README's examples quote is in what ``make figures`` recorded of
    the same command (``...`` marks a cut)."""
    text = README.read_text(encoding="utf-8")
    quoted = 0
    for command, output in re.findall(r"^\| `(\w+)` \| `[^`]*` \| `([^`]*)` \|", text, re.M):
        if command in OUTPUT_OF:
            made = _words((ROOT / "doc" / "figures" / OUTPUT_OF[command]).read_text("utf-8"))
            for part in output.split("..."):
                assert _words(part) in made, f"README.md: antislip {command} prints no {part!r}"
            quoted += 1
    assert quoted >= 3
