"""Write the sibling-script diffs into docs/attacks.md (between the DIFF markers).

python tools/publish_diffs.py          # rewrite the blocks
python tools/publish_diffs.py --check  # exit 1 if the published diffs are stale (a test runs this)
"""

import difflib
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, "docs", "attacks.md")
PAIRS = [("ppo_valuediff.py", "ppo_rnd_raw.py"), ("ppo_rnd_raw.py", "ppo_rnd_victim_aware.py")]


def unified(a: str, b: str) -> str:
    la = open(os.path.join(ROOT, a)).read().splitlines()
    lb = open(os.path.join(ROOT, b)).read().splitlines()
    return "\n".join(difflib.unified_diff(la, lb, a, b, n=1, lineterm=""))


def render(text: str) -> str:
    for a, b in PAIRS:
        block = f"<!-- DIFF {a} {b} -->\n```diff\n{unified(a, b)}\n```\n<!-- END DIFF -->"
        pattern = re.compile(rf"<!-- DIFF {re.escape(a)} {re.escape(b)} -->.*?<!-- END DIFF -->", re.S)
        text = pattern.sub(lambda _: block, text)
    return text


if __name__ == "__main__":
    current = open(DOC).read()
    new = render(current)
    if "--check" in sys.argv:
        sys.exit(0 if new == current else 1)
    with open(DOC, "w") as f:
        f.write(new)
