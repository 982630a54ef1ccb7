#!/usr/bin/env python3
"""List every value in which two reproduction results files differ, timings left out.

`cargo xtask reproduce --out A` and `--out B` write `A/results.json` and `B/results.json`;

    scripts/resultsdiff.py A/results.json B/results.json

prints one line per differing leaf (its path, both values) and the count, exact comparison
(no tolerance: this is the check that a change kept every result's bits, which
`reproduce --check`'s tolerances cannot tell). `timings_s` is skipped. Exit status 0 when
the files agree, 1 otherwise. docs/build.md ("Machines") and docs/lstmed.md ("Speed") use it.

Standard library only.
"""
import json
import sys

SKIP = {'timings_s'}


def walk(a, b, path, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if not path and k in SKIP:
                continue
            if k not in a or k not in b:
                out.append((f'{path}/{k}', a.get(k, '(absent)'), b.get(k, '(absent)')))
            else:
                walk(a[k], b[k], f'{path}/{k}', out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((path, f'{len(a)} items', f'{len(b)} items'))
            return
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f'{path}[{i}]', out)
    elif a != b or type(a) is not type(b):
        out.append((path, a, b))


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        a = json.load(f)
    with open(sys.argv[2]) as f:
        b = json.load(f)
    out = []
    walk(a, b, '', out)
    for path, x, y in out:
        print(f'{path}: {x!r} -> {y!r}')
    print(f'{len(out)} values differ (timings left out)')
    sys.exit(1 if out else 0)


if __name__ == '__main__':
    main()
