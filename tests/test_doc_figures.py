"""The measured numbers of the README and the docs come from docs/figures.json (python -m
pmexo_fmu.docgen.figures, from the result folders of pmexo reproduce, pmexo study and pmexo
converge): each is marked with its key, equal to the file's value within its own printed
rounding, every key is stated somewhere, and the README states none without a marker."""

import json
import re
from pathlib import Path


from pmexo_fmu.docgen.figures import FIGURES, MARKER

ROOT = Path(__file__).resolve().parents[1]
MEASURED = re.compile(r"(?<![\w.>])([−-]?\d+\.\d+)\s?(°/s|°|kPa|deg|s\b|%)")
"""A measured number as the docs write one: a decimal with a unit (set points, subjects'
heights and torques, the scenarios' inputs, are whole numbers)."""


def _prose(text: str) -> str:
    """The text outside code blocks and inline code (commands and their options are not figures)."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return re.sub(r"`[^`\n]*`", "", text)


def _figures():
    return json.loads(Path(FIGURES).read_text())


DOCS = sorted((ROOT / "docs").glob("*.md"))


def _check(text: str, figures: dict, unmarked: bool = True) -> list[str]:
    problems = []
    for key, shown in MARKER.findall(text):
        if key not in figures:
            problems.append(f"{key}: not in docs/figures.json")
            continue
        value = float(shown.replace("−", "-"))
        mantissa, _, exponent = shown.replace("−", "-").partition("e")
        decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
        tolerance = 0.5 * 10.0 ** (int(exponent or 0) - decimals) + (1e-9 if not exponent else 0.0)
        if abs(figures[key] - value) > tolerance:
            problems.append(f"{key}: the page says {shown}, docs/figures.json {figures[key]!r}")
    for number, unit in MEASURED.findall(_prose(MARKER.sub("", text))) if unmarked else ():
        problems.append(f"{number} {unit}: a measured number with no marker naming its key in docs/figures.json")
    return problems


def test_every_measured_number_in_the_readme_is_the_generated_files():
    text = (ROOT / "README.md").read_text()
    assert MARKER.search(text), "the README marks its measured numbers"
    assert _check(text, _figures()) == []


def test_a_number_edited_by_hand_or_stated_unmarked_is_caught():
    figures = _figures()
    text = (ROOT / "README.md").read_text()
    edited = text.replace("<!-- fig:gait_rms_deg -->0.9", "<!-- fig:gait_rms_deg -->1.5", 1)
    assert edited != text and any("gait_rms_deg" in p for p in _check(edited, figures))
    assert _check(text + "\nThe knee tracks to 0.42° RMS.\n", figures) == [
        "0.42 °: a measured number with no marker naming its key in docs/figures.json"]
    assert any("no_such_key" in p for p in _check(text + "<!-- fig:no_such_key -->1.0", figures))


def test_every_marked_number_in_the_docs_is_the_generated_files():
    figures = _figures()
    problems = {doc.name: _check(doc.read_text(), figures, unmarked=False) for doc in DOCS}
    assert {k: v for k, v in problems.items() if v} == {}
    assert MARKER.search((ROOT / "docs" / "cosimulation.md").read_text())  # the step-size studies' numbers


def test_every_generated_number_is_stated():
    used = {k for doc in [ROOT / "README.md", *DOCS] for k, _ in MARKER.findall(doc.read_text())}
    assert {k for k in _figures() if not k.startswith("_")} == used
