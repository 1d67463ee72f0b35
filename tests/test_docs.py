"""The documentation against the code: the generated configuration page, the site's layout, the README's size."""

import re
from pathlib import Path

import yaml

from legged_fault.config import _child, override, to_plain
from legged_fault.config_reference import COMMAND, render
from legged_fault.train import TrainCfg

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "docs" / "configuration_reference.md"
KEY_ROW = re.compile(r"^\| `([A-Za-z0-9_.]+)` \|", re.MULTILINE)


def test_configuration_reference_matches_the_dataclasses():
    assert REFERENCE.read_text() == render(), f"docs/configuration_reference.md is stale: run `{COMMAND}`"


def test_every_key_of_the_reference_is_accepted_by_override():
    keys = KEY_ROW.findall(REFERENCE.read_text())
    assert len(keys) > 150 and "task.rewards.terms.foot_clearance.params.height" in keys
    cfg = TrainCfg()
    for key in keys:
        node = cfg
        for part in key.split("."):
            node = _child(node, part)
        # the key exists and takes its own value (a term's function by its import path)
        override(cfg, key, to_plain(node) if callable(node) else node)


def _nav_pages(nav) -> list[str]:
    pages = []
    for item in nav:
        value = next(iter(item.values())) if isinstance(item, dict) else item
        pages += _nav_pages(value) if isinstance(value, list) else [value]
    return pages


def test_the_site_lists_every_page_and_adds_no_plugin():
    site = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    assert site["theme"]["name"] == "material"
    assert "plugins" not in site and "hooks" not in site
    pages = sorted(str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md"))
    assert sorted(_nav_pages(site["nav"])) == pages


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_bytes()) <= 8192
