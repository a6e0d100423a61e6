"""Compare two fidelity scorecards (their CSVs): which verdicts moved, and which values moved most.

    .venv/bin/python tools/scorecard_diff.py BEFORE.csv AFTER.csv [--top 10] [--labels before after]

For a closing note's before / after, or for a sensitivity run (the same tree on another engine,
another seed). Prints markdown: the in-counts, every row whose verdict changed with both values,
and the ``--top`` largest relative moves among the rows whose verdict did not.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

ERR_READ = "cannot read scorecard {path}: {reason} (pass the scorecard.csv a `tactilereflex fidelity` run wrote)"
ERR_KEYS = "the two scorecards list different statistics ({n} keys only in one): compare runs of the same scorecard version"


def load(path: str | Path) -> dict[str, dict[str, str]]:
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ValueError(ERR_READ.format(path=path, reason=exc.strerror or exc)) from exc
    if not rows or "key" not in rows[0] or "verdict" not in rows[0]:
        raise ValueError(ERR_READ.format(path=path, reason="no key / verdict columns"))
    return {row["key"]: row for row in rows}


def _value(row: dict[str, str]) -> float:
    try:
        return float(row["sim_value"])
    except (KeyError, ValueError):
        return math.nan


def _fmt(row: dict[str, str]) -> str:
    v = _value(row)
    if row.get("sim_k") and row.get("sim_n"):
        return f"{row['sim_k']}/{row['sim_n']}"
    return "not measured" if not math.isfinite(v) else f"{v:.3g}"


def diff(a: dict[str, dict[str, str]], b: dict[str, dict[str, str]], labels: tuple[str, str], top: int) -> str:
    only = set(a) ^ set(b)
    if only:
        raise ValueError(ERR_KEYS.format(n=len(only)))
    n_in = [sum(r["verdict"] == "in" for r in s.values()) for s in (a, b)]
    n_meas = [sum(r["verdict"] in ("in", "out") for r in s.values()) for s in (a, b)]
    lines = [f"| | {labels[0]} | {labels[1]} |", "|---|---:|---:|",
             f"| in / measured | {n_in[0]} / {n_meas[0]} | {n_in[1]} / {n_meas[1]} |", ""]
    moved = [k for k in a if a[k]["verdict"] != b[k]["verdict"]]
    lines += [f"**Verdicts that moved ({len(moved)}):**", ""]
    if moved:
        lines += [f"| statistic | paper | {labels[0]} | {labels[1]} |", "|---|---|---|---|"]
        lines += [f"| `{k}` {a[k]['statistic']} | {a[k]['paper_text']} | {_fmt(a[k])} ({a[k]['verdict']}) | "
                  f"{_fmt(b[k])} ({b[k]['verdict']}) |" for k in moved]
    rel = []
    for k in a:
        if k in moved:
            continue
        va, vb = _value(a[k]), _value(b[k])
        if math.isfinite(va) and math.isfinite(vb) and va != vb:
            rel.append((abs(vb - va) / max(abs(va), abs(vb)), k))
    rel.sort(reverse=True)
    if not rel:
        return "\n".join([*lines, "", "No other value moved."]) + "\n"
    lines += ["", f"**Largest moves with the same verdict (top {min(top, len(rel))} of {len(rel)} that moved):**", "",
              f"| statistic | {labels[0]} | {labels[1]} | change |", "|---|---|---|---:|"]
    lines += [f"| `{k}` | {_fmt(a[k])} | {_fmt(b[k])} | {100 * r:.0f} % |" for r, k in rel[:top]]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--top", type=int, default=10)
    p.add_argument("--labels", nargs=2, default=("before", "after"))
    args = p.parse_args(argv)
    try:
        print(diff(load(args.before), load(args.after), tuple(args.labels), args.top), end="")
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
