"""The measured numbers of the README and the docs come from docs/figures.json (python -m
pmexo_fmu.docgen.figures, from the result folders of pmexo reproduce, pmexo study and pmexo
converge): each is marked with its key, equal to the file's value within its own printed
rounding, every key is stated somewhere, and the README states none without a marker."""

import json
import re
from pathlib import Path


from pmexo_fmu.docgen.figures import FIGURES, MARKER

GIVEN = "<!-- given -->"
"""Marks a number that no run measures: a setting, a tolerance, a constant derived from the
parameters (the scan below passes over a number right after a comment)."""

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


def _outside_study_blocks(text: str) -> str:
    """A doc without its studies' reports (generated whole; the last test checks them)."""
    from pmexo_fmu.docgen.figures import STUDY_BLOCK

    return STUDY_BLOCK.sub("", text)


def test_every_measured_number_in_the_docs_is_the_generated_files():
    """Each doc's marked numbers equal the file's; a decimal with a unit that no marker names is a
    setting, a tolerance or a constant derived from the parameters only when ``<!-- given -->``
    says so."""
    figures = _figures()
    problems = {doc.name: _check(_outside_study_blocks(doc.read_text()), figures) for doc in DOCS}
    assert {k: v for k, v in problems.items() if v} == {}
    assert MARKER.search((ROOT / "docs" / "cosimulation.md").read_text())  # the step-size studies' numbers


def test_a_doc_number_stated_unmarked_is_caught_and_a_given_one_is_not():
    figures = _figures()
    text = (ROOT / "docs" / "model.md").read_text()
    assert GIVEN in text
    assert _check(text + "\nS1 relaxed tracks to 0.61° RMS.\n", figures) == [
        "0.61 °: a measured number with no marker naming its key in docs/figures.json"]
    assert _check(text + f"\nThe clamp is {GIVEN}0.375 deg.\n", figures) == []


def test_every_generated_number_is_stated():
    used = {k for doc in [ROOT / "README.md", *DOCS] for k, _ in MARKER.findall(doc.read_text())}
    assert {k for k in _figures() if not k.startswith("_")} == used


def test_the_studies_reports_in_the_docs_are_the_generated_ones():
    """docs/beyond.md shows each study's report as the study wrote it: a table edited by hand, or a
    block whose report is not in docs/figures.json, is caught."""
    from pmexo_fmu.docgen.figures import STUDY_BLOCK

    figures = _figures()
    blocks = {m.group(2): m.group(3) for doc in DOCS for m in STUDY_BLOCK.finditer(doc.read_text())}
    assert set(blocks) == {k[len("_study_"):] for k in figures if k.startswith("_study_")} == {"integral", "assist", "latency"}
    for name, text in blocks.items():
        assert text == figures[f"_study_{name}"], f"docs: the {name} study's block differs from docs/figures.json"


def test_the_docs_figures_are_the_generated_ones():
    """docs/img holds each figure as the command that draws it wrote it (copied by python -m
    pmexo_fmu.docgen.figures, which keeps their SHA-256): a figure replaced or edited by hand, or one
    the docs show that no run draws, is caught."""
    import hashlib

    from pmexo_fmu.docgen.figures import IMAGES

    images = _figures()["_images"]
    assert set(images) == set(IMAGES)
    shown = {n for doc in [ROOT / "README.md", *DOCS] for n in re.findall(r"img/([\w-]+\.png)", doc.read_text())}
    assert shown <= set(images), f"figures the docs show that no run draws: {sorted(shown - set(images))}"
    for name, digest in images.items():
        assert hashlib.sha256((ROOT / "docs" / "img" / name).read_bytes()).hexdigest() == digest, \
            f"docs/img/{name} is not the figure its run drew"
