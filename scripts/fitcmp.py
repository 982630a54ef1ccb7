#!/usr/bin/env python3
"""Compare EDM fits tables (`cargo xtask calibrate --out fits.csv`) against the first one.

For each table: the evaluations spent, the mean and worst fit RMSE (and the mean's change
against the first table), the median of each gene, and each gene's two-sample
Kolmogorov-Smirnov p-value against the first table (asymptotic, as in Numerical Recipes'
`probks`). docs/calibrate.md ("Measured, fifth round") compares budgets with it:

    scripts/fitcmp.py fits-reference.csv fits-default.csv [more.csv ...]

Standard library only.
"""
import csv
import math
import sys

GENES = ['a', 'b', 'delta', 'theta0', 'c1']


def load(path):
    with open(path, newline='') as f:
        return {r['run_id']: r for r in csv.DictReader(f)}


def ks_p(a, b):
    """Two-sample KS p-value of samples a and b (1 when they are identical)."""
    a, b = sorted(a), sorted(b)
    n, m = len(a), len(b)
    i = j = 0
    d = 0.0
    while i < n and j < m:
        x = min(a[i], b[j])
        while i < n and a[i] <= x:
            i += 1
        while j < m and b[j] <= x:
            j += 1
        d = max(d, abs(i / n - j / m))
    if d == 0:
        return 1.0
    en = math.sqrt(n * m / (n + m))
    lam = (en + 0.12 + 0.11 / en) * d
    p = 2 * sum((-1) ** (k - 1) * math.exp(-2 * k * k * lam * lam) for k in range(1, 101))
    return max(0.0, min(1.0, p))


def median(v):
    v = sorted(v)
    n = len(v)
    return (v[n // 2] + v[(n - 1) // 2]) / 2


def main(paths):
    ref = load(paths[0])
    ref_mean = sum(float(r['rmse_mps']) for r in ref.values()) / len(ref)
    for path in paths:
        t = load(path)
        rmse = [float(r['rmse_mps']) for r in t.values()]
        mean = sum(rmse) / len(rmse)
        evals = sum(int(r['evaluations']) for r in t.values())
        col = lambda table, g: [float(r[g]) for r in table.values()]
        ks = [ks_p(col(t, g), col(ref, g)) for g in GENES]
        meds = [median(col(t, g)) for g in GENES]
        print(f"{path}: evaluations {evals}, mean RMSE {mean:.6f} m/s "
              f"({100 * (mean / ref_mean - 1):+.2f} %), worst {max(rmse):.3f}; "
              f"medians {' '.join(f'{g}={m:.3f}' for g, m in zip(GENES, meds))}; "
              f"KS p {' '.join(f'{g}={k:.2f}' for g, k in zip(GENES, ks))}")


if __name__ == '__main__':
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
