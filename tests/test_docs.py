"""The documents a clone follows stay true to the code: every "Sec. x.y" the repository cites resolves in
docs/formulation.md, and docs/formula_index.md names formulas, code and tests that exist."""
import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FORMULATION = ROOT / "docs" / "formulation.md"
INDEX = ROOT / "docs" / "formula_index.md"
CITING = ("flexwarp", "kernels", "tests", "bench", "examples", "docs")
SUFFIXES = {".py", ".md", ".toml"}
SKIP_PARTS = {"out", "__pycache__"}

NUMBER = r"\d+(?:\.\d+)*"
CITATION = re.compile(rf"Sec\.\s+({NUMBER}(?:\s*(?:,|and)\s*{NUMBER})*)")
HEADING = re.compile(rf"^#{{2,4}}\s+({NUMBER})\.?\s", re.M)
EQUATION = re.compile(r"\((\d+\.\d+)\)\s*\|?\s*$", re.M)
REFERENCE = re.compile(r"`([\w./-]+\.py)::([\w.]+)`")


def sections() -> set[str]:
    return set(HEADING.findall(FORMULATION.read_text()))


def citing_files():
    for top in CITING:
        for path in sorted((ROOT / top).rglob("*")):
            if path.suffix in SUFFIXES and path.is_file() and not SKIP_PARTS & set(path.relative_to(ROOT).parts):
                yield path
    yield ROOT / "README.md"


def citations(text: str) -> list[str]:
    out = []
    for group in CITATION.findall(text):
        out += re.findall(NUMBER, group)
    return out


def test_citation_parser():
    assert citations("(Sec. 4.3 and 5), Sec. 6.1, 6.2; Sec. 2.4 (c); Sec. 6.6, own computation") == [
        "4.3", "5", "6.1", "6.2", "2.4", "6.6"]
    assert citations("formulation Sec.\n  1, 8.1.") == ["1", "8.1"]


def test_every_cited_section_exists_in_formulation():
    have = sections()
    assert {"0", "1.1", "1.5", "2.4", "4.4", "5.2", "6.6", "7.3", "8.1"} <= have
    missing = []
    for path in citing_files():
        if not path.exists():
            continue
        text = path.read_text(errors="replace")
        for sec in citations(text):
            if sec not in have:
                line = text[: text.find(f"Sec. {sec}")].count("\n") + 1 if f"Sec. {sec}" in text else "?"
                missing.append(f"{path.relative_to(ROOT)}:{line}: Sec. {sec}")
    assert not missing, "sections cited but absent from docs/formulation.md:\n" + "\n".join(missing)


def index_rows():
    rows = []
    for line in INDEX.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and len(cells) == 4 and not set(cells[0]) <= {"-"} and cells[0] != "formula" \
                and cells[0] != "result":
            rows.append(cells)
    return rows


def test_every_numbered_formula_is_indexed():
    numbered = EQUATION.findall(FORMULATION.read_text())
    assert len(numbered) >= 50 and len(set(numbered)) == len(numbered), "equation labels must be unique"
    indexed = {m.group(1) for row in index_rows() if (m := re.match(r"\((\d+\.\d+)\)", row[0]))}
    assert sorted(set(numbered) - indexed, key=lambda s: tuple(map(int, s.split(".")))) == []
    assert indexed <= set(numbered), "the index names formulas formulation.md does not number"


def defined_names(path: Path) -> set[str]:
    """Top-level functions, classes and assignments of a module, and Class.method for its classes."""
    tree = ast.parse(path.read_text())
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
            if isinstance(node, ast.ClassDef):
                names |= {f"{node.name}.{f.name}" for f in node.body if isinstance(f, ast.FunctionDef)}
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    return names


def test_index_entries_name_existing_code_and_tests():
    rows = index_rows()
    assert len(rows) > 60
    cache, bad = {}, []
    for row in rows:
        code, tests = REFERENCE.findall(row[2]), REFERENCE.findall(row[3])
        if not code or not tests or any(not p.startswith("tests/") for p, _ in tests):
            bad.append(f"{row[0]}: needs code in column 3 and tests/...::test_... in column 4")
        for path, name in code + tests:
            file = ROOT / path
            if not file.is_file():
                bad.append(f"{row[0]}: no file {path}")
                continue
            if path not in cache:
                cache[path] = defined_names(file)
            if name not in cache[path] or (path.startswith("tests/") and not name.startswith("test_")):
                bad.append(f"{row[0]}: {path} has no {name}")
    assert not bad, "docs/formula_index.md is stale:\n" + "\n".join(bad)


@pytest.mark.parametrize("doc", ["formulation.md", "formula_index.md", "validation.md"])
def test_documents_link_each_other(doc):
    text = (ROOT / "docs" / doc).read_text()
    for target in re.findall(r"\]\(([\w./-]+\.md)\)", text):
        assert (ROOT / "docs" / target).is_file(), f"{doc} links to missing {target}"


PATH_MENTION = re.compile(r"\b(?:flexwarp|kernels|tests|bench|examples|docs)/[\w./-]*\.(?:py|md|toml|png|csv)\b")
NAMING = ("docs/formulation.md", "docs/formula_index.md", "docs/validation.md", "flexwarp/verify")


def test_files_the_documents_name_exist():
    """A file path written in the verification documents or the verify package (e.g. kernels/joint_charts.py)
    names a file of the repository: a module that moves leaves no stale name behind there."""
    texts = []
    for name in NAMING:
        path = ROOT / name
        texts += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    stale = []
    for path in texts:
        text = path.read_text()
        for m in PATH_MENTION.finditer(text):
            if not (ROOT / m.group(0)).exists():
                stale.append(f"{path.relative_to(ROOT)}:{text[: m.start()].count(chr(10)) + 1}: {m.group(0)}")
    assert not stale, "files named but absent:\n" + "\n".join(stale)
