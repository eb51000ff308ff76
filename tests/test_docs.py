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
    flags = set()
    for line in buf.getvalue().splitlines():  # an option line: the flags and their metavars, two spaces, the help
        m = re.match(r"[\s│]*(-.*?)(\s{2,}|│|$)", line)
        if m:
            flags |= set(re.findall(r"--[a-z0-9][a-z0-9-]*", m.group(1)))
    return flags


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
        used = [t.strip("[]").split("=")[0] for t in tokens]  # a synopsis puts optional flags in brackets
        bad += [f"{doc}: {path} {t}" for t in used if t.startswith("--") and t not in flags[path]]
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
    """The README's results table is what benchmarks/report.py writes as runs.md from the
    committed runs' eval.json and curves (and the committed runs.md is that too): no number typed in."""
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    import report

    sweep = os.path.join(ROOT, "results", "sweep-rtg")
    runs = [r for r in report.find_runs(sweep) if r["eval"] is not None]
    for r in runs:
        r["curves"] = report.read_scalars(r["run_dir"], report.TAGS.values())
    table = report.runs_markdown(runs, report.parse_args(["--sweep-dir", sweep]))
    assert len(runs) >= 5 and table.count("\n") == len(runs) + 1
    assert table in open(os.path.join(ROOT, "README.md")).read()
    assert open(os.path.join(sweep, "report", "runs.md")).read() == table + "\n"
