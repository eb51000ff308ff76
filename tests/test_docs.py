"""The docs publish the sibling diffs; they must match the scripts."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_published_diffs_are_current():
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "publish_diffs.py"), "--check"])
    assert r.returncode == 0, "docs/attacks.md diffs are stale: run python tools/publish_diffs.py"


def test_published_diffs_are_not_empty():
    text = open(os.path.join(ROOT, "docs", "attacks.md")).read()
    assert text.count("```diff") == 2
    assert "+def rnd_input" in text and "victim_value.phi(x)" in text
