"""The README states the handshake the contract defines."""
import re
from pathlib import Path

from msg_defs import contract

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_handshake_section_is_the_contracts():
    text = README.read_text(encoding="utf-8")
    begin, end = "<!-- handshake:begin -->", "<!-- handshake:end -->"
    assert begin in text and end in text
    assert (text.split(begin, 1)[1].split(end, 1)[0].strip()
            == contract.markdown_handshake().strip())


def test_readme_is_rendered_from_the_contract_with_every_section():
    text = README.read_text(encoding="utf-8")
    for name in contract.README_SECTIONS:
        assert f"<!-- {name}:begin -->" in text, f"README.md lacks the {name} section"
    assert contract.render_readme(text) == text, "render: python -m msg_defs.contract README.md"


def test_readme_names_every_absolute_topic_and_no_other():
    text = " ".join(README.read_text(encoding="utf-8").split())
    sentence = text.split("Topic names are relative", 1)[1].split("are absolute.", 1)[0]
    named = set(re.findall(r"`(/[a-z_/]+)`", sentence)) - {contract.ROOT_NAMESPACE}
    assert named == set(contract.ABSOLUTE_TOPICS), sentence
