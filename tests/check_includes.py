#!/usr/bin/env python3
"""The stage rule (docs/design.md, "Stages"): every `#include "libfemo/<stage>/..."` in
libfemo/<stage>/ and tools/ must name the stage itself or one libfemo/stages.txt allows it, and ITK
headers are included only in libfemo/io. Prints each violation as file:line and exits 1 if any.
Usage: check_includes.py SOURCE_DIR"""
import pathlib
import re
import sys

root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
allowed = {}
for line in (root / "libfemo" / "stages.txt").read_text().splitlines():
    m = re.match(r"^([a-z]+):(.*)$", line)
    if m:
        allowed[m.group(1)] = set(m.group(2).split()) | {m.group(1)}

include = re.compile(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]')
violations = []
checked = 0
for path in sorted(list((root / "libfemo").rglob("*")) + list((root / "tools").rglob("*"))):
    if path.suffix not in (".h", ".hpp", ".cpp", ".cc") or not path.is_file():
        continue
    rel = path.relative_to(root)
    stage = "tools" if rel.parts[0] == "tools" else rel.parts[1]
    if stage not in allowed:
        violations.append(f"{rel}: folder '{stage}' is not a stage of libfemo/stages.txt")
        continue
    for number, text in enumerate(path.read_text(errors="replace").splitlines(), 1):
        m = include.match(text)
        if not m:
            continue
        checked += 1
        target = m.group(1)
        if target.startswith("libfemo/"):
            used = target.split("/")[1]
            if used not in allowed[stage]:
                violations.append(f"{rel}:{number}: stage '{stage}' includes '{target}' "
                                  f"(allowed: {', '.join(sorted(allowed[stage]))})")
        elif re.match(r"itk[A-Z]", pathlib.PurePath(target).name) and stage != "io":
            violations.append(f"{rel}:{number}: ITK header '{target}' outside libfemo/io")

for v in violations:
    print(v)
print(f"{checked} includes checked, {len(violations)} violations")
sys.exit(1 if violations else 0)
