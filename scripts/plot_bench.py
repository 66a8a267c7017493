#!/usr/bin/env python3
"""Charts of a `bench --json` run (matplotlib, Agg backend: no display needed).

    bench --json > bench.json && scripts/plot_bench.py bench.json --out DIR
    bench --json | scripts/plot_bench.py - --out DIR

Writes into DIR:
  error_vs_offset.png   every trial's position (mm) and orientation (deg) error against the level's initial
                        offset, per pipeline, for the ideal and (when run) the realistic suite; log scale, with
                        the success limits (5 mm, 0.5 deg)
  time_per_stage.png    median ms per stage (kinematics, virtual scan, preprocessing, registration, the rest
                        of the total) per pipeline and level, with the median total on top
  success_rate.png      success rate and wrongly accepted rate per pipeline and level, per suite
Each figure names the machine, the date, the trials per level and the seed of the run.
"""
import argparse
import json
import math
import os
import random
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)

SUCCESS_MM = 5.0
SUCCESS_DEG = 0.5
PIPELINES = [("paper", "tab:red", "o"), ("default", "tab:blue", "s")]
STAGES = [("forward_kinematics", "kinematics", "0.55"), ("virtual_scan", "virtual scan", "tab:green"),
          ("preprocess", "preprocessing", "tab:orange"), ("registration", "registration", "tab:blue")]
DEFAULT_LEVELS = {"small": (0.03, 3.0), "medium": (0.10, 10.0), "large": (0.25, 25.0)}


def load(path):
    if path == "-":
        return json.load(sys.stdin)
    with open(path) as f:
        return json.load(f)


def suites(bench):
    """(name, {pipeline: {level: L}}) of the suites present in the run."""
    out = []
    if bench.get("pipelines"):
        out.append(("ideal suite (the world is the model)", bench["pipelines"]))
    if bench.get("realistic", {}).get("pipelines"):
        out.append(("realistic suite (the world differs from the model)", bench["realistic"]["pipelines"]))
    return [(name, p) for name, p in out if any(p.get(k) for k, _, _ in PIPELINES)]


def level_names(bench, pipes):
    names = []
    for key, _, _ in PIPELINES:
        for level in pipes.get(key, {}):
            if level not in names:
                names.append(level)
    order = list(DEFAULT_LEVELS)
    return sorted(names, key=lambda n: order.index(n) if n in order else len(order))


def level_offset(bench, level):
    """(distance m, angle deg) of a level's initial guess."""
    info = bench.get("levels", {}).get(level)
    if info:
        return info["distance_m"], info["angle_deg"]
    return DEFAULT_LEVELS.get(level, (float("nan"), float("nan")))


def level_label(bench, level):
    d, a = level_offset(bench, level)
    return "%s\n%.0f cm, %.0f deg" % (level, d * 100.0, a) if math.isfinite(d) else level


def footer(fig, bench):
    parts = [bench.get("machine", "machine unknown"), bench.get("date", "date unknown")]
    if "trials_per_level" in bench:
        parts.append("%d trials per level" % bench["trials_per_level"])
    if "seed" in bench:
        parts.append("seed %d" % bench["seed"])
    fig.text(0.01, 0.005, "bench --json: " + "; ".join(parts), fontsize=7, color="0.35", ha="left", va="bottom")


def floor_log(values, floor):
    return [max(v, floor) if v is not None and math.isfinite(v) else float("nan") for v in values]


def error_vs_offset(bench, out_dir):
    runs = suites(bench)
    if not runs:
        return None
    fig, axes = plt.subplots(len(runs), 2, figsize=(11, 4.2 * len(runs)), squeeze=False)
    jitter = random.Random(1)
    for row, (title, pipes) in enumerate(runs):
        levels = level_names(bench, pipes)
        for col, (key, unit, limit, floor) in enumerate(
                [("translation_mm", "mm", SUCCESS_MM, 0.01), ("rotation_deg", "deg", SUCCESS_DEG, 0.001)]):
            ax = axes[row][col]
            for p, (name, colour, marker) in enumerate(PIPELINES):
                xs, ys = [], []
                for i, level in enumerate(levels):
                    L = pipes.get(name, {}).get(level)
                    if not L:
                        continue
                    per_trial = L.get("per_trial", {}).get(key)
                    values = per_trial if per_trial is not None else [L[key]["median"], L[key]["p95"]]
                    centre = i + (p - 0.5) * 0.3
                    xs += [centre + jitter.uniform(-0.1, 0.1) for _ in values]
                    ys += floor_log(values, floor)
                ax.scatter(xs, ys, s=12, c=colour, marker=marker, alpha=0.6, linewidths=0,
                           label="%s pipeline" % name)
                for i, level in enumerate(levels):
                    L = pipes.get(name, {}).get(level)
                    if L:
                        centre = i + (p - 0.5) * 0.3
                        ax.hlines(max(L[key]["median"], floor), centre - 0.13, centre + 0.13, colors=colour, lw=2)
            ax.axhline(limit, color="tab:green", lw=1, ls="--", label="success limit %g %s" % (limit, unit))
            ax.set_yscale("log")
            ax.set_xticks(range(len(levels)))
            ax.set_xticklabels([level_label(bench, l) for l in levels])
            ax.set_xlim(-0.6, len(levels) - 0.4)
            ax.set_xlabel("initial offset of the guess (level)")
            ax.set_ylabel("%s error (%s, log scale)" % ("position" if col == 0 else "orientation", unit))
            ax.set_title("%s: %s" % (title, "position" if col == 0 else "orientation"), fontsize=9)
            ax.grid(True, which="major", axis="y", alpha=0.3)
            if row == 0 and col == 0:
                ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Error of every trial against the initial offset (bar: median)", fontsize=11)
    footer(fig, bench)
    fig.tight_layout(rect=(0, 0.03, 1, 0.97))
    path = os.path.join(out_dir, "error_vs_offset.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def time_per_stage(bench, out_dir):
    runs = suites(bench)
    if not runs:
        return None
    fig, axes = plt.subplots(1, len(runs), figsize=(6.5 * len(runs), 5.2), squeeze=False)
    for col, (title, pipes) in enumerate(runs):
        ax = axes[0][col]
        labels, x = [], 0
        for name, _, _ in PIPELINES:
            for level in level_names(bench, pipes):
                L = pipes.get(name, {}).get(level)
                if not L:
                    continue
                ms = L["ms"]
                bottom = 0.0
                for key, stage, colour in STAGES:
                    v = ms.get(key, 0.0) or 0.0
                    ax.bar(x, v, bottom=bottom, color=colour, width=0.7, label=stage if x == 0 else None)
                    bottom += v
                rest = max(0.0, (ms.get("total") or 0.0) - bottom)
                ax.bar(x, rest, bottom=bottom, color="0.85", width=0.7, hatch="//", edgecolor="0.6",
                       label="rest of the total (start search, quality checks)" if x == 0 else None)
                ax.text(x, bottom + rest, "%.0f" % (ms.get("total") or 0.0), ha="center", va="bottom", fontsize=8)
                labels.append("%s\n%s" % (name, level))
                x += 1
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels, fontsize=8)
        ax.set_ylabel("median time per calibration (ms)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_ylim(0, ax.get_ylim()[1] * 1.08)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", bbox_to_anchor=(0.5, 0.04), ncol=len(names), fontsize=8,
               frameon=False)
    fig.suptitle("Median milliseconds per stage (one frame; figure on top: median total)", fontsize=11)
    footer(fig, bench)
    fig.tight_layout(rect=(0, 0.1, 1, 0.95))
    path = os.path.join(out_dir, "time_per_stage.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def success_rate(bench, out_dir):
    runs = suites(bench)
    if not runs:
        return None
    fig, axes = plt.subplots(1, len(runs), figsize=(6.5 * len(runs), 4.8), squeeze=False)
    for col, (title, pipes) in enumerate(runs):
        ax = axes[0][col]
        levels = level_names(bench, pipes)
        width = 0.2
        for p, (name, colour, _) in enumerate(PIPELINES):
            for k, (key, what, style) in enumerate([("success_rate", "success", {}),
                                                     ("wrongly_accepted_rate", "wrongly accepted",
                                                      {"hatch": "xx", "edgecolor": "black"})]):
                xs = [i + (2 * p + k - 1.5) * width for i in range(len(levels))]
                values = [100.0 * pipes.get(name, {}).get(l, {}).get(key, float("nan")) for l in levels]
                ax.bar(xs, values, width=width * 0.92, color=colour, alpha=0.85 if k == 0 else 0.45,
                       label="%s: %s" % (name, what), **style)
                for xv, v in zip(xs, values):
                    if math.isfinite(v):
                        ax.text(xv, v + 1, "%.0f" % v, ha="center", va="bottom", fontsize=7)
        ax.set_xticks(range(len(levels)))
        ax.set_xticklabels([level_label(bench, l) for l in levels])
        ax.set_ylim(0, 112)
        ax.set_ylabel("trials (%)")
        ax.set_xlabel("initial offset of the guess (level)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", bbox_to_anchor=(0.5, 0.04), ncol=len(names), fontsize=8,
               frameon=False)
    fig.suptitle("Success (under 5 mm and 0.5 deg) and wrongly accepted results (accepted, yet 5 mm or 0.5 deg "
                 "off or more)", fontsize=10)
    footer(fig, bench)
    fig.tight_layout(rect=(0, 0.1, 1, 0.95))
    path = os.path.join(out_dir, "success_rate.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def print_summary(bench):
    """The suites as a short table on stdout (what the charts show, in figures)."""
    print("%s, %s" % (bench.get("machine", "machine unknown"), bench.get("date", "date unknown")))
    for title, pipes in suites(bench):
        print(title)
        print("%-8s %-7s %6s %8s %9s %10s %10s %10s %9s" % ("pipeline", "level", "trials", "success", "wrong_acc",
                                                          "t_med_mm", "t_p95_mm", "r_med_deg", "total_ms"))
        for name, _, _ in PIPELINES:
            for level in level_names(bench, pipes):
                L = pipes.get(name, {}).get(level)
                if L:
                    print("%-8s %-7s %6d %7.0f%% %8.0f%% %10.2f %10.2f %10.3f %9.1f" % (
                        name, level, L["trials"], 100.0 * L["success_rate"],
                        100.0 * L.get("wrongly_accepted_rate", float("nan")), L["translation_mm"]["median"],
                        L["translation_mm"]["p95"], L["rotation_deg"]["median"], L["ms"]["total"]))
    if "tracking_update_ms" in bench:
        print("tracking update: median %.1f ms, p95 %.1f ms" % (bench["tracking_update_ms"]["median"],
                                                               bench["tracking_update_ms"]["p95"]))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("json", nargs="?", default="-", help="output of bench --json (a file, or - for stdin)")
    parser.add_argument("--out", default=".", help="directory for the PNG files (created if missing)")
    parser.add_argument("--quiet", action="store_true", help="no summary table on stdout")
    args = parser.parse_args()
    try:
        bench = load(args.json)
    except (OSError, ValueError) as e:
        sys.stderr.write("plot_bench: cannot read %s: %s\n" % (args.json, e))
        return 2
    if not suites(bench):
        sys.stderr.write("plot_bench: %s has no ideal or realistic suite to draw (bench --real has no charts)\n"
                         % args.json)
        return 2
    if not args.quiet:
        print_summary(bench)
        sys.stdout.flush()
    os.makedirs(args.out, exist_ok=True)
    for path in (error_vs_offset(bench, args.out), time_per_stage(bench, args.out), success_rate(bench, args.out)):
        if path:
            sys.stderr.write("plot_bench: wrote %s\n" % path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
