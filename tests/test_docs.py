"""The docs publish the sibling diffs, which must match the scripts, and commands, which must run as shown."""

import contextlib
import glob
import io
import os
import re
import runpy
import shlex
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_published_diffs_are_current():
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "publish_diffs.py"), "--check"])
    assert r.returncode == 0, "docs/attacks.md diffs are stale: run python tools/publish_diffs.py"


def test_published_diffs_are_not_empty():
    text = open(os.path.join(ROOT, "docs", "attacks.md")).read()
    assert text.count("```diff") == 2
    assert "+def rnd_input" in text and "victim_value.phi(x)" in text


# The commands the docs show must run as shown: every flag one the script takes, every
# committed file they name present. (Commands in code blocks: fenced or indented by 4 spaces.)
DOCS = [
    "README.md",
    *sorted(glob.glob("docs/*.md", root_dir=ROOT)),
    *sorted(glob.glob("results/**/README.md", root_dir=ROOT, recursive=True)),
]
REPO_DIRS = ("results/", "envs/", "docs/", "tools/", "benchmarks/", "tests/")
OUTPUTS = ("--out", "--out-dir", "--json", "--markdown")  # flags whose value a command writes


def doc_commands():
    """(doc, tokens) of each `python ...` command in the docs' code blocks, continuation lines joined."""
    out = []
    for doc in DOCS:
        fenced, cmd = False, None
        for line in open(os.path.join(ROOT, doc)):
            if line.lstrip().startswith("```"):
                fenced = not fenced
                continue
            in_code = fenced or line.startswith("    ")
            text = line.split(" #")[0].strip() if in_code else ""
            if cmd is None and text.startswith("python "):
                cmd = ""
            if cmd is not None:
                cmd += " " + text.rstrip("\\")
                if not text.endswith("\\"):
                    out.append((doc, shlex.split(cmd)))
                    cmd = None
    return out


def script_path(tokens):
    if tokens[1] == "-m":
        path = tokens[2].replace(".", "/") + ".py"
        return path if os.path.exists(os.path.join(ROOT, path)) else None
    return tokens[1] if tokens[1].endswith(".py") and "<" not in tokens[1] else None


def help_flags(path):
    """The flags in `python path --help` (run in this process: tyro and argparse print it and exit)."""
    buf = io.StringIO()
    argv, sys.argv = sys.argv, [path, "--help"]
    try:
        with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
            runpy.run_path(os.path.join(ROOT, path), run_name="__main__")
    finally:
        sys.argv = argv
    return set(re.findall(r"--[a-z0-9][a-z0-9-]*", buf.getvalue()))


def test_doc_commands_use_flags_the_scripts_take():
    commands = doc_commands()
    assert len(commands) > 30  # the parser found the docs' commands
    flags, bad = {}, []
    for doc, tokens in commands:
        path = script_path(tokens)
        if path is None:
            continue
        if path not in flags:
            flags[path] = help_flags(path)
        bad += [f"{doc}: {path} {t}" for t in tokens if t.startswith("--") and t.split("=")[0] not in flags[path]]
    assert len(flags) > 8
    assert not bad, "flags the scripts do not take:\n" + "\n".join(bad)


def test_doc_commands_name_committed_files_that_exist():
    missing = []
    for doc, tokens in doc_commands():
        for prev, t in zip(tokens, tokens[1:]):
            if prev in OUTPUTS:
                continue
            if t.startswith(REPO_DIRS) and not any(c in t for c in "<*{") and not os.path.exists(os.path.join(ROOT, t)):
                missing.append(f"{doc}: {t}")
    assert not missing, "files the docs' commands name are missing:\n" + "\n".join(missing)


def test_readme_results_table_is_the_reports():
    """The README's results table is the committed report's runs.md (benchmarks/report.py writes
    it from the runs' eval.json and curves), not numbers typed in."""
    table = open(os.path.join(ROOT, "results", "sweep-rtg", "report", "runs.md")).read().strip()
    assert table.count("\n") >= 3 and "| run | steps |" in table
    assert table in open(os.path.join(ROOT, "README.md")).read()
