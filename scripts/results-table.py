#!/usr/bin/env python3
"""Prints the Markdown table of docs/results.md from pipeline runs' report.json files.

Usage: scripts/results-table.py runs/real/*/report.json
"""
import json
import sys


def fmt(x, digits=1):
    return "-" if x is None else f"{x:.{digits}f}"


rows = []
for path in sys.argv[1:]:
    with open(path) as f:
        r = json.load(f)
    dataset = r["dataset"].split(":")[0].rsplit("/", 1)[-1].replace(".hdf5", "")
    diag = (r.get("model_report") or {}).get("diagnostics") or {}
    rows.append((
        dataset,
        r["method"],
        r["lambda"],
        r["score"],
        r["final_eval"]["score_mean"],
        r["final_eval"]["score_std"],
        max((p["score"] for p in r["curve"] if p["score"] is not None), default=None),
        r["model_parameters"],
        r["seconds_model"] / 60,
        r["seconds_policy"] / 60,
    ))
print("| dataset | method | lambda | score (mean of last 10 evals) | agent.emo, 10 episodes | best eval | model parameters | model min | policy min |")
print("|---|---|---|---|---|---|---|---|---|")
for d, m, lam, s, fe, fs, best, params, tm, tp in sorted(rows):
    model = "reused" if tm < 0.05 else f"{tm:.1f}"
    print(f"| {d} | {m} | {lam:g} | {fmt(s)} | {fmt(fe)} ± {fmt(fs)} | {fmt(best)} | {params:,} | {model} | {tp:.1f} |")
