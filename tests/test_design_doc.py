"""Every ``docs/DESIGN.md §N`` cited in the package, the README, the notebooks, the tools and
the robot models names a section that exists, with the content the citation expects."""

from __future__ import annotations

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "docs" / "DESIGN.md"
CITATION = re.compile(r"DESIGN(?:\.md)?\s*(?:§|section\s+)\s*(\d+(?:\.\d+)*)")
HEADING = re.compile(r"^#{2,4}\s+(\d+(?:\.\d+)*)\.?\s+(.*)$", re.MULTILINE)
#: Words each top-level section's heading must hold: the numbers are stable.
TOPICS = {
    "1": "pipeline",
    "2": "mathematics",
    "2.1": "LSML",
    "2.2": "graph",
    "2.3": "geodesic",
    "3": "metric",
    "3.3": "RMSE",
    "4": "KHR-1HV",
    "5": "step planner",
    "6": "walk",
    "7": "Drake",
}


def _sources() -> dict[str, str]:
    files = [
        *(ROOT / "drake_manifold").rglob("*.py"),
        *(ROOT / "tools").glob("*.py"),
        *(ROOT / "sdf").glob("*.sdf"),
        ROOT / "README.md",
    ]
    texts = {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8") for p in files}
    for notebook in (ROOT / "notebooks").glob("*.ipynb"):
        cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
        texts[str(notebook.relative_to(ROOT))] = "\n".join("".join(c["source"]) for c in cells)
    return texts


def _headings() -> dict[str, str]:
    return {number: title for number, title in HEADING.findall(DESIGN.read_text("utf-8"))}


def test_design_doc_has_its_stable_sections():
    headings = _headings()
    for number, word in TOPICS.items():
        assert number in headings, f"docs/DESIGN.md has no section {number}"
        assert word.lower() in headings[number].lower(), (number, headings[number])


def test_every_cited_design_section_exists():
    headings = _headings()
    cited = {}
    for name, text in _sources().items():
        for number in CITATION.findall(text):
            cited.setdefault(number, []).append(name)
    assert cited, "no citation of docs/DESIGN.md found: the pattern is wrong"
    missing = {n: where for n, where in cited.items() if n not in headings}
    assert not missing, f"cited sections missing from docs/DESIGN.md: {missing}"


def test_citations_name_the_file():
    # "DESIGN §3" alone does not say where to look; cite "docs/DESIGN.md §3".
    for name, text in _sources().items():
        for match in re.finditer(r"(\S*)DESIGN(\.md)?\s*(§|section)", text):
            assert match.group(1).endswith("docs/") and match.group(2), (name, match.group(0))
