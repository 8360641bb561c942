#!/usr/bin/env python3
"""Round-by-round statistics of a `tools/interleave_mitsuba.sh` log: paths per second of
each attend build over Mitsuba's in the same round, the median of those ratios with a
distribution-free 95 % confidence interval (order statistics of the binomial), and an
exact one-sided sign test of "attend is faster". Pairing by round cancels the shared
VM's slow stretches, which move both renderers of a round alike; the sign test and the
interval assume nothing about the shape of what is left. Used for BENCHMARKS.md.

    tools/interleave_mitsuba.sh 15 256 PYTHON BIN > rounds.txt
    tools/paired_rounds.py rounds.txt
"""
import re
import sys
from math import comb


def rounds(lines):
    """Per round, (label, M paths/s) in the log's order."""
    out = []
    for line in lines:
        if line.startswith("round"):
            out.append([])
            continue
        if not out:
            continue
        m = re.search(r"mitsuba (\w+) .* ([0-9.]+) M paths/s", line)
        if m:
            out[-1].append(("mitsuba " + m.group(1), float(m.group(2))))
            continue
        m = re.search(r"^\s*(\S+): .*\(([0-9.]+) s rendering\), (\d+) samples", line)
        if m:
            out[-1].append((m.group(1), int(m.group(3)) / float(m.group(2)) / 1e6))
    return out


def median(xs):
    s = sorted(xs)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def median_interval(xs, level=0.95):
    """The widest-inside interval [x_(k), x_(n+1-k)] (1-based order statistics) that
    covers the median with probability at least `level`, or None for too few rounds."""
    s = sorted(xs)
    n = len(s)
    best = None
    for k in range(1, n // 2 + 1):
        # P(x_(k) <= median <= x_(n+1-k)) = 1 - 2 P(Bin(n, 1/2) <= k - 1).
        tail = sum(comb(n, i) for i in range(k)) / 2**n
        if 1 - 2 * tail >= level:
            best = (s[k - 1], s[n - k])
    return best


def sign_test(ratios):
    """One-sided exact p of at least this many rounds above 1 if each were a coin toss
    (ties dropped)."""
    above = sum(r > 1 for r in ratios)
    n = sum(r != 1 for r in ratios)
    return above, n, sum(comb(n, i) for i in range(above, n + 1)) / 2**n


def main():
    data = [r for r in rounds(open(sys.argv[1]))]
    # Every label of the log, in the order of its first round; a round is complete
    # when it has each once, in whatever order (the script rotates it).
    labels = [label for label, _ in data[0]]
    full = [r for r in data if sorted(label for label, _ in r) == sorted(labels)]
    print(f"{len(full)} complete rounds of {len(data)}")
    for label in labels:
        values = [dict(r)[label] for r in full]
        print(f"  {label}: median {median(values):.3f} M paths/s "
              f"({min(values):.3f}-{max(values):.3f})")
    for peer in (lbl for lbl in labels if lbl.startswith("mitsuba")):
        for label in (lbl for lbl in labels if not lbl.startswith("mitsuba")):
            ratios = [dict(r)[label] / dict(r)[peer] for r in full]
            ci = median_interval(ratios)
            above, n, p = sign_test(ratios)
            ci_text = f"95 % CI {ci[0]:.3f}-{ci[1]:.3f}" if ci else "too few rounds for a CI"
            print(f"{label} / {peer}: " + " ".join(f"{x:.2f}" for x in ratios))
            print(f"  median {median(ratios):.3f}, {ci_text}; ahead in {above} of {n} "
                  f"rounds, sign test p = {p:.4f}")


if __name__ == "__main__":
    main()
