"""What a reader needs is in the repository: no citations of files outside it, the paper by its title."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT_DIRS = ("tactilereflex_gym", "wrappers", "policies", "examples", "benchmarks", "docs", "tests")
OUTSIDE = ("../shared", "shared/seeds", "shared/DESIGN", "DESIGN.md")
PAPER_TITLE = "Noise-Statistics-Driven Vision-Tactile Reflex Control for Force-Sensitive Manipulation"


def _texts():
    yield ROOT / "README.md"
    for d in TEXT_DIRS:
        for path in sorted((ROOT / d).rglob("*")):
            if path.suffix in (".py", ".md", ".txt", ".toml") and path != Path(__file__).resolve():
                yield path


def test_no_citation_of_files_outside_the_repository():
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
            for p in _texts() for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
            if any(s in line for s in OUTSIDE)]
    assert hits == [], "\n".join(hits)


def test_readme_cites_the_paper_by_its_title():
    readme = " ".join((ROOT / "README.md").read_text().split())  # line breaks as spaces
    assert f"TactileReflex: {PAPER_TITLE}" in readme
