#!/usr/bin/env python3
"""Lists Rust and TypeScript functions longer than a limit (default 150
lines), outside tests: `python3 scripts/long-functions.py [LIMIT]`. Exits 1
when there is one. Braces are counted with strings, characters and comments
skipped, which is exact for this code base's style."""
import os, re, sys

LIMIT = int(sys.argv[1]) if len(sys.argv) > 1 else 150
ROOTS = ["proto", "cluster", "gateway", "bench", "web/src", "e2e"]
SKIP = ("/target/", "/node_modules/", "/gen/", "/dist/", "/test-results/")


def code_only(text):
    """The text with strings, chars and comments blanked (newlines kept)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i)); i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j])); i = j
        elif c in "\"`":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            out.append(re.sub(r"[^\n]", " ", text[i:j + 1])); i = j + 1
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:i + 4]):
            m = re.match(r"'(\\.|[^\\'])'", text[i:i + 4])
            out.append(" " * len(m.group(0))); i += len(m.group(0))
        else:
            out.append(c); i += 1
    return "".join(out)


FN = {".rs": re.compile(r"\bfn\s+(\w+)"), ".ts": re.compile(r"\bfunction\s+(\w+)|(\w+)\s*\([^()]*\)\s*(?::[^={]+)?\{|(\w+)\s*=\s*(?:async\s*)?\([^()]*\)\s*(?::[^=]+)?=>\s*\{")}


def long_functions(path):
    ext = os.path.splitext(path)[1]
    text = code_only(open(path, encoding="utf-8").read())
    if ext == ".rs":
        text = text.split("#[cfg(test)]")[0]
    found = []
    for m in FN[ext].finditer(text):
        name = next(g for g in m.groups() if g)
        if name in ("if", "for", "while", "switch", "catch", "function"):
            continue
        start = text.find("{", m.end() - 1 if ext == ".ts" else m.end())
        semi = text.find(";", m.end())
        if start < 0 or (ext == ".rs" and 0 <= semi < start):
            continue
        depth, j = 0, start
        while j < len(text):
            depth += {"{": 1, "}": -1}.get(text[j], 0)
            if depth == 0:
                break
            j += 1
        lines = text.count("\n", m.start(), j) + 1
        if lines > LIMIT:
            found.append((lines, name, text.count("\n", 0, m.start()) + 1))
    return found


bad = 0
for root in ROOTS:
    for dp, _, fs in os.walk(root):
        if any(s in dp + "/" for s in SKIP):
            continue
        for f in fs:
            if not (f.endswith(".rs") or (f.endswith(".ts") and not f.endswith((".test.ts", ".spec.ts", ".d.ts")))):
                continue
            p = os.path.join(dp, f)
            for lines, name, line in long_functions(p):
                print(f"{p}:{line}: {name} is {lines} lines")
                bad += 1
print(f"{bad} functions over {LIMIT} lines outside tests" if bad else f"no function over {LIMIT} lines outside tests")
sys.exit(1 if bad else 0)
