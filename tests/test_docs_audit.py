"""Docs audit (issue 34): every number in the prose of the README and of docs/ stands there for a reason that
docs/audit.toml gives and this test checks (an input, a reference, an interface, a constant, a default, a
test that asserts it), or is a result that the page's docs/PAGE_numbers.py prints (pages still listed as
``pending`` there). A number with no reason fails, and so does a reason whose number left the page."""

import importlib
import re
import tomllib
from pathlib import Path

import pytest

from pendulab.experiment.schema import EXPERIMENT

ROOT = Path(__file__).parents[1]
AUDIT = tomllib.loads((ROOT / "docs" / "audit.toml").read_text())
PAGES = {p: reasons for p, reasons in AUDIT.items() if p != "pending"}
NUMBER = re.compile(r"(?<![\w.\-/])[-−±]?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w.]*\w)")
KINDS = ("input:", "reference:", "interface:", "constant:", "default:", "checked:", "tutorial")


def prose(text: str) -> str:
    """The page without its code blocks, inline code, link targets and HTML tags: what it claims in words."""
    text = re.sub(r"```.*?```", " ", text, flags=re.S)
    text = re.sub(r"`[^`]*`", " ", text)
    text = re.sub(r"\]\([^)]*\)", "]", text)
    return re.sub(r"<[^>]+>", " ", text)


def numbers(page: str) -> set[str]:
    return set(NUMBER.findall(prose((ROOT / page).read_text())))


def test_every_page_is_audited_or_pending():
    pages = {"README.md"} | {str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.md")}
    assert pages == set(PAGES) | set(AUDIT["pending"]), "add the page to docs/audit.toml"
    assert not set(PAGES) & set(AUDIT["pending"])


@pytest.mark.parametrize("page", sorted(PAGES))
def test_every_number_in_the_prose_has_its_reason(page):
    found, reasons = numbers(page), PAGES[page]
    assert not found - set(reasons), f"{page}: numbers with no reason in docs/audit.toml: {sorted(found - set(reasons))}"
    assert not set(reasons) - found, f"{page}: reasons for numbers no longer there: {sorted(set(reasons) - found)}"
    for number, why in reasons.items():
        assert why.startswith(KINDS), f"{page}: {number} = {why!r}: must begin with one of {KINDS}"
        value = float(number.replace("−", "-").lstrip("±"))
        if why.startswith("constant:"):
            module, _, name = why.removeprefix("constant:").strip().rpartition(".")
            assert getattr(importlib.import_module(f"pendulab.{module}"), name) == value, f"{page}: {number}: {why}"
        elif why.startswith("default:"):
            table, key = why.removeprefix("default:").strip().split(".")
            assert value in EXPERIMENT[table].type[key].default, f"{page}: {number}: {why}"
        elif why.startswith("checked:"):
            file, test = why.removeprefix("checked:").strip().split("::")
            assert re.search(rf"^def {test}\(", (ROOT / file).read_text(), re.M), f"{page}: {number}: no {why}"
        elif why == "tutorial":
            assert page.startswith("docs/tutorials/"), f"{page}: {number}: only a tutorial's code runs as a test"


def test_the_audit_finds_a_claim_with_no_reason(tmp_path):
    """What the audit reads as a claim: a number in words, not one in code."""
    assert NUMBER.findall(prose("it took 80 s, `--n 1000` and\n```\nx = 3\n```\n[a](b/2.md)")) == ["80"]
