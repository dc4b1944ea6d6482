#!/usr/bin/env python3
"""Checks that README.md and docs/*.md point at things that exist.

Usage: scripts/check-docs.py [REPO_ROOT]

- Every repository path quoted in backticks (`scripts/reproduce.sh`,
  `models/sac1-paper-seed3{,-best}.pt`, braces expanded) exists. Paths git
  ignores (runs/, build/, deploy/token) are made by commands, and those with a
  placeholder in capitals (seedS, NAME, DIR) stand for many: neither is checked.
- Every test named as `Suite.Name` is defined by a TEST, TEST_F or TEST_P in
  tests/ or by an add_test in a CMakeLists.txt (`Service.Method` of
  proto/desac.proto is an RPC, not a test).
- Every relative Markdown link, [text](target) or ![image](target), names a
  file that exists (relative to the linking file), and its #anchor, if any, is
  a heading of that file as GitHub names it (lower case, punctuation dropped,
  spaces to hyphens, -1, -2 after repeats; headings in code blocks are not
  headings).

Prints one line per dangling reference (file:line: what) and exits 1 if there
is any, 0 otherwise.
"""
import functools
import itertools
import pathlib
import re
import subprocess
import sys

TOP_DIRS = ("actor", "bench", "cli", "common", "deploy", "docs", "env", "eval", "job", "learner", "model",
            "models", "proto", "python", "replay", "rpc", "scripts", "tests", ".ci")
QUOTED = re.compile(r"`([^`\n]+)`")
PATH = re.compile(r"^(?:\./)?((?:%s)/[\w.\-{},/*]*)$" % "|".join(re.escape(d) for d in TOP_DIRS))
PLACEHOLDER = re.compile(r"[A-Z]")
TEST_NAME = re.compile(r"^([A-Z]\w*)\.([A-Z]\w*)$")
TEST_DEFINITION = re.compile(r"\bTEST(?:_F|_P)?\(\s*(\w+)\s*,\s*(\w+)\s*\)")
PARAMETRIZED_SUITE = re.compile(r"INSTANTIATE_TEST_SUITE_P\(\s*(\w+)\s*,\s*(\w+)")
ADD_TEST = re.compile(r"add_test\(NAME\s+([\w.]+)")
SERVICE = re.compile(r"service\s+(\w+)\s*\{(.*?)^\}", re.S | re.M)
RPC = re.compile(r"\brpc\s+(\w+)\s*\(")
LINK = re.compile(r"\]\(([^()\s]+)\)")
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^\s*(```|~~~)")


def expand_braces(text):
    """a{b,c}d{e,} -> [abde, abd, acde, acd] (no nesting)."""
    parts = re.split(r"(\{[^{}]*\})", text)
    choices = [p[1:-1].split(",") if p.startswith("{") else [p] for p in parts]
    return ["".join(c) for c in itertools.product(*choices)]


def defined_tests(root):
    tests = set()
    for source in (root / "tests").rglob("*.cc"):
        text = source.read_text(errors="replace")
        for suite, name in TEST_DEFINITION.findall(text):
            tests.add(f"{suite}.{name}")
        # INSTANTIATE_TEST_SUITE_P(Prefix, Suite, ...) runs as Prefix/Suite.Name/N.
        for prefix, suite in PARAMETRIZED_SUITE.findall(text):
            for defined in list(tests):
                if defined.startswith(suite + "."):
                    tests.add(f"{prefix}/{defined}")
    for cmake in root.rglob("CMakeLists.txt"):
        if "build" in cmake.relative_to(root).parts[:1]:
            continue
        tests.update(ADD_TEST.findall(cmake.read_text(errors="replace")))
    return tests


def rpc_names(root):
    names = set()
    for proto in (root / "proto").glob("*.proto"):
        for service, body in SERVICE.findall(proto.read_text(errors="replace")):
            names.update(f"{service}.{method}" for method in RPC.findall(body))
    return names


def ignored_by_git(root, path):
    """Whether git ignores `path` (as a file or as a folder); outside a git
    work tree (exit 128) nothing can be told, so nothing is reported."""
    result = subprocess.run(["git", "-C", str(root), "check-ignore", path, path + "/"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return result.returncode != 1


@functools.lru_cache(maxsize=None)
def anchors(markdown):
    """The #anchors GitHub gives the headings of `markdown` (read once per file)."""
    seen, result, fenced = {}, set(), False
    for line in markdown.read_text(errors="replace").splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        heading = None if fenced else HEADING.match(line)
        if not heading:
            continue
        slug = re.sub(r"[^\w\- ]", "", heading.group(1).lower()).replace(" ", "-")
        repeat = seen.get(slug, 0)
        seen[slug] = repeat + 1
        result.add(slug if repeat == 0 else f"{slug}-{repeat}")
    return result


def dangling_links(root, doc, number, line):
    problems = []
    for target in LINK.findall(line):
        if re.match(r"^[a-z][a-z0-9+.\-]*:", target):  # http:, https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        linked = (doc.parent / file).resolve() if file else doc
        if root not in linked.parents and linked != root:
            problems.append(f"{doc.relative_to(root)}:{number}: link outside the repository {file}")
        elif not linked.exists():
            problems.append(f"{doc.relative_to(root)}:{number}: link to a missing file {file}")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            problems.append(f"{doc.relative_to(root)}:{number}: no heading #{anchor} in {linked.relative_to(root)}")
    return problems


def dangling(root, doc, tests):
    problems = []
    for number, line in enumerate(doc.read_text(errors="replace").splitlines(), 1):
        problems += dangling_links(root, doc, number, line)
        for quoted in QUOTED.findall(line):
            token = quoted.strip()
            test = TEST_NAME.match(token)
            if test and "/" not in token and not re.search(r"\.(md|sh|py|cc|h|pt|json|png|yml|txt)$", token):
                if token not in tests:
                    problems.append(f"{doc.relative_to(root)}:{number}: no test named {token}")
                continue
            path = PATH.match(token)
            if not path:
                continue
            for candidate in expand_braces(path.group(1)):
                if "*" in candidate or PLACEHOLDER.search(candidate.split("/", 1)[1] if "/" in candidate else ""):
                    if not any(root.glob(candidate)) and "*" in candidate:
                        problems.append(f"{doc.relative_to(root)}:{number}: nothing matches {candidate}")
                    continue
                if not (root / candidate).exists() and not ignored_by_git(root, candidate):
                    problems.append(f"{doc.relative_to(root)}:{number}: no such path {candidate}")
    return problems


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()
    tests = defined_tests(root) | rpc_names(root)
    docs = [root / "README.md", *sorted((root / "docs").glob("*.md")), *sorted((root / "models").glob("*.md"))]
    problems = [p for doc in docs if doc.exists() for p in dangling(root, doc, tests)]
    for p in problems:
        print(p)
    if problems:
        print(f"{len(problems)} dangling reference(s) in the docs")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
