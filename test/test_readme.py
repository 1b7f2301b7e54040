"""The manual's wire-contract page states the handshake the contract defines, and its guide the
absolute topics."""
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
