"""CITATION.cff: valid Citation File Format 1.2.0 (its required keys, only its keys), zswarm's
own facts as pyproject.toml has them, and the paper the emulator reproduces among its references."""

import re
import tomllib

import yaml

from conftest import ROOT_DIR

CFF = yaml.safe_load((ROOT_DIR / "CITATION.cff").read_text())
PROJECT = tomllib.loads((ROOT_DIR / "pyproject.toml").read_text())["project"]
#: the keys CFF 1.2.0 defines at the top level (its schema allows no others)
CFF_KEYS = {
    "abstract", "authors", "cff-version", "commit", "contact", "date-released", "doi", "identifiers", "keywords",
    "license", "license-url", "message", "preferred-citation", "references", "repository", "repository-artifact",
    "repository-code", "title", "type", "url", "version",
}  # fmt: skip
#: CFF 1.2.0's pattern for a DOI (the bare DOI, not the resolver URL)
DOI = re.compile(r"^10\.\d{4,9}(\.\d+)?/[A-Za-z0-9:/_;\-\.\(\)\[\]\\]+$")


def _is_person_or_entity(a) -> bool:
    return isinstance(a, dict) and bool(a.get("family-names") or a.get("name"))


def test_the_citation_file_has_cffs_required_keys_and_only_its_keys():
    assert CFF["cff-version"] == "1.2.0"
    assert {"cff-version", "message", "title", "authors"} <= CFF.keys() <= CFF_KEYS, CFF.keys() - CFF_KEYS
    assert isinstance(CFF["message"], str) and CFF["message"].strip()
    assert CFF["authors"] and all(_is_person_or_entity(a) for a in CFF["authors"])
    assert CFF["type"] in ("software", "dataset")


def test_the_citation_file_says_what_pyproject_says():
    assert str(CFF["version"]) == PROJECT["version"]
    assert CFF["license"] == PROJECT["license"]["text"]
    assert "zswarm" in CFF["title"]


def test_the_paper_zswarm_reproduces_is_among_its_references():
    """Amorim et al., JINT 2024: the title the README names, its five authors, its DOI."""
    refs = CFF["references"]
    assert all({"type", "title", "authors"} <= r.keys() and r["authors"] for r in refs)
    paper = next(r for r in refs if r.get("doi") == "10.1007/s10846-024-02108-0")
    assert DOI.match(paper["doi"]) and paper["type"] == "article" and paper["year"] == 2024
    assert paper["journal"] == "Journal of Intelligent & Robotic Systems"
    assert [a["family-names"] for a in paper["authors"]] == ["Amorim", "Nascimento", "Chaudhary", "Ferrante", "Saska"]
    readme = " ".join((ROOT_DIR / "README.md").read_text().split())
    assert f"*{paper['title']}*" in readme
