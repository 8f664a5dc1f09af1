"""The README's measured numbers come from docs/figures.json (python -m pmexo_fmu.doc_figures,
from the result folders of pmexo reproduce and pmexo study): each is marked with its key, equal
to the file's value within its own printed rounding, and none is stated without a marker."""

import json
import re
from pathlib import Path


from pmexo_fmu.doc_figures import FIGURES, MARKER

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


def _check(text: str, figures: dict) -> list[str]:
    problems = []
    for key, shown in MARKER.findall(text):
        if key not in figures:
            problems.append(f"{key}: not in docs/figures.json")
            continue
        value = float(shown.replace("−", "-"))
        decimals = len(shown.split(".")[1]) if "." in shown else 0
        if abs(figures[key] - value) > 0.5 * 10 ** -decimals + 1e-9:
            problems.append(f"{key}: the README says {shown}, docs/figures.json {figures[key]!r}")
    for number, unit in MEASURED.findall(_prose(MARKER.sub("", text))):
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


def test_every_generated_number_is_stated():
    text = (ROOT / "README.md").read_text()
    used = {k for k, _ in MARKER.findall(text)}
    assert {k for k in _figures() if not k.startswith("_")} == used
