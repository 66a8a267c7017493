#!/usr/bin/env python3
"""Runs `calibrate` on frames written by independent_frames.py and scores it against their truth.

For each frame and level, the guess is the true camera moved by exactly the level's distance in a random
direction and turned by exactly its angle about a random axis through its centre (as the bench's are). Success:
under 5 mm and 0.5 deg. Accepted: `calibrate` exits 0 (converged). Wrongly accepted: accepted, yet 5 mm or
0.5 deg or more off, as a fraction of all runs. Prints one table row a level, or JSON with --json.

    scripts/independent_eval.py DIR [DIR ...] [--levels small,medium] [--camera-info] [--params P.yaml] [--group N]
        [--verbose [--commands]]
"""
import argparse
import json
import math
import os
import random
import shlex
import statistics
import subprocess
import sys

LEVELS = {"small": (0.03, 3.0), "medium": (0.10, 10.0), "large": (0.25, 25.0)}


def read_truth(path):
    vals = {}
    with open(path) as f:
        for line in f:
            key, _, rest = line.partition(":")
            vals[key.strip()] = [float(v) for v in rest.strip().strip("[]").split(",")]
    return vals["translation"], vals["rotation_xyzw"]


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz]


def rpy_of(q):
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def unit(rng):
    while True:
        v = [rng.gauss(0, 1) for _ in range(3)]
        n = math.sqrt(sum(c * c for c in v))
        if n > 1e-6:
            return [c / n for c in v]


def guess(t, q, dist_m, angle_deg, rng):
    d = unit(rng)
    a = unit(rng)
    h = math.radians(angle_deg) / 2
    turn = [a[0] * math.sin(h), a[1] * math.sin(h), a[2] * math.sin(h), math.cos(h)]
    return [t[i] + dist_m * d[i] for i in range(3)], qmul(turn, q)  # turned in the base frame about its centre


def errors(t, q, t_est, q_est):
    dt = math.sqrt(sum((t[i] - t_est[i]) ** 2 for i in range(3)))
    dot = abs(sum(q[i] * q_est[i] for i in range(4))) / math.sqrt(sum(c * c for c in q_est))
    return dt * 1000.0, math.degrees(2 * math.acos(min(1.0, dot)))


def read_mismatch(path):
    """mismatch.yaml of independent_frames.py: depth_offset_m, depth_scale, joint_offsets_rad: {joint: rad}."""
    out = {"joint_offsets_rad": {}}
    section = None
    with open(path) as f:
        for line in f:
            key, _, value = line.strip().partition(":")
            if line.startswith("  ") and section:
                out[section][key] = float(value)
            elif value.strip():
                out[key] = float(value)
            else:
                section = key
    return out


def correction_errors(truth, corrections):
    """The errors of what calibrate estimated (a held one counts as 0)."""
    errs = {}
    if "depth_offset_m" in corrections:
        errs["depth_offset_error_mm"] = abs(corrections["depth_offset_m"]["value"] - truth["depth_offset_m"]) * 1000
    if "depth_scale" in corrections:
        errs["depth_scale_error_pct"] = abs(corrections["depth_scale"]["value"] - truth["depth_scale"]) * 100
    joints = corrections.get("joint_offsets_rad", {})
    estimated = [abs(v["value"] - truth["joint_offsets_rad"].get(j, 0.0)) for j, v in joints.items() if v["estimated"]]
    if joints:
        errs["joint_offset_errors_deg"] = [math.degrees(e) for e in estimated]
        errs["joints_estimated"] = len(estimated)
        errs["joints"] = len(joints)
    return errs


def pct(values, p):
    s = sorted(values)
    return s[min(len(s) - 1, int(round(p / 100.0 * (len(s) - 1))))] if s else float("nan")


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--levels", default="small,medium")
    ap.add_argument("--camera-info", action="store_true", help="give calibrate the camera_info.yaml")
    ap.add_argument("--params", help="a parameter YAML for calibrate")
    ap.add_argument("--calibrate", default=os.path.join(here, "..", ".catkin_ws", "devel", "lib",
                                                        "virtual_sensor_calibration", "calibrate"))
    ap.add_argument("--group", type=int, default=1, help="solve N consecutive frames of one camera together")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--verbose", action="store_true", help="one line a run on stderr")
    ap.add_argument("--commands", action="store_true", help="with --verbose, each run's calibrate command too")
    args = ap.parse_args()

    rng = random.Random(args.seed)
    rows = {}
    for level in args.levels.split(","):
        dist_m, angle_deg = LEVELS[level]
        runs = []
        for d in args.dirs:
            mismatch_path = os.path.join(d, "mismatch.yaml")
            mismatch = read_mismatch(mismatch_path) if os.path.exists(mismatch_path) else None
            frames = sorted((f for f in os.listdir(d) if f.startswith("frame_")), key=lambda f: int(f[6:]))
            groups = [frames[i:i + args.group] for i in range(0, len(frames) - args.group + 1, args.group)]
            for group in groups:
                fd = os.path.join(d, group[0]) + ("" if len(group) == 1 else f"+{len(group) - 1}")
                t, q = read_truth(os.path.join(d, group[0], "truth.yaml"))
                for f in group[1:]:
                    if read_truth(os.path.join(d, f, "truth.yaml")) != (t, q):
                        sys.exit(f"{d}: {f} is not seen by the camera of {group[0]} (write them with --fixed-camera)")
                t0, q0 = guess(t, q, dist_m, angle_deg, rng)
                cmd = [args.calibrate, "--urdf", os.path.join(d, "robot.urdf")]
                for f in group:
                    cmd += ["--frame", os.path.join(d, f, "joints.yaml"), os.path.join(d, f, "cloud.pcd")]
                cmd += ["--initial", " ".join(f"{v:.9f}" for v in list(t0) + list(rpy_of(q0))), "--json"]
                if args.camera_info:
                    cmd += ["--camera-info", os.path.join(d, "camera_info.yaml")]
                if args.params:
                    cmd += ["--params", args.params]
                proc = subprocess.run(cmd, capture_output=True, text=True)
                if proc.returncode not in (0, 3):
                    runs.append({"frame": fd, "exit": proc.returncode, "error": proc.stderr.strip()[-300:]})
                    if args.verbose:
                        print(f"{fd} {level}: exit {proc.returncode}: {proc.stderr.strip()[-300:]}", file=sys.stderr)
                    continue
                out = json.loads(proc.stdout)
                e_mm, e_deg = errors(t, q, out["translation"], out["rotation_xyzw"])
                run = {"frame": fd, "exit": proc.returncode, "mm": e_mm, "deg": e_deg,
                       "ms": out["time_ms"]["total"], "reason": out.get("reason", "")}
                if mismatch is not None and "corrections" in out:
                    run.update(correction_errors(mismatch, out["corrections"]))
                sigma_m = out.get("uncertainty", {}).get("translation_m")
                if sigma_m:
                    run["actual_over_predicted"] = e_mm / 1000.0 / sigma_m
                runs.append(run)
                if args.verbose:
                    print(f"{fd} {level}: {e_mm:.2f} mm {e_deg:.3f} deg exit {proc.returncode} "
                          f"{run['ms']:.0f} ms {run['reason'][:100]}", file=sys.stderr)
                    if args.commands:
                        print("  " + " ".join(shlex.quote(c) for c in cmd), file=sys.stderr)
        solved = [r for r in runs if "mm" in r]
        ok = [r for r in solved if r["mm"] < 5.0 and r["deg"] < 0.5]
        accepted = [r for r in solved if r["exit"] == 0]
        wrong = [r for r in accepted if not (r["mm"] < 5.0 and r["deg"] < 0.5)]
        n = max(1, len(runs))
        rows[level] = {
            "runs": len(runs), "input_errors": len(runs) - len(solved), "success_rate": len(ok) / n,
            "accepted_rate": len(accepted) / n, "wrongly_accepted_rate": len(wrong) / n,
            "translation_mm": {"median": statistics.median([r["mm"] for r in solved]) if solved else None,
                               "p95": pct([r["mm"] for r in solved], 95)},
            "rotation_deg": {"median": statistics.median([r["deg"] for r in solved]) if solved else None,
                             "p95": pct([r["deg"] for r in solved], 95)},
            "accepted_translation_mm_median": statistics.median([r["mm"] for r in accepted]) if accepted else None,
            "ms_median": statistics.median([r["ms"] for r in solved]) if solved else None,
        }
        for key in ("depth_offset_error_mm", "depth_scale_error_pct"):
            values = [r[key] for r in solved if key in r]
            if values:
                rows[level][key] = {"median": statistics.median(values), "p95": pct(values, 95)}
        joint_errors = [e for r in solved for e in r.get("joint_offset_errors_deg", [])]
        if any("joints" in r for r in solved):
            rows[level]["joint_offset_error_deg"] = {
                "median": statistics.median(joint_errors) if joint_errors else None, "p95": pct(joint_errors, 95),
                "estimated": sum(r.get("joints_estimated", 0) for r in solved),
                "of": sum(r.get("joints", 0) for r in solved)}
        ratios = [r["actual_over_predicted"] for r in solved if "actual_over_predicted" in r]
        rows[level]["actual_over_predicted"] = {"median": statistics.median(ratios) if ratios else None,
                                                "p95": pct(ratios, 95)}
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    def ratio(a):
        return f"{a['median']:.2f}, {a['p95']:.2f}" if a["median"] is not None else "none predicted"

    print("| level | runs | success | accepted | wrongly accepted | position median / p95 (mm) | "
          "orientation median / p95 (deg) | actual / predicted (median, p95) | ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for level, r in rows.items():
        extra = []
        if "depth_offset_error_mm" in r:
            extra.append(f"depth offset error {r['depth_offset_error_mm']['median']:.2f} mm")
        if "depth_scale_error_pct" in r:
            extra.append(f"depth scale error {r['depth_scale_error_pct']['median']:.3f} %")
        if "joint_offset_error_deg" in r:
            j = r["joint_offset_error_deg"]
            extra.append(f"joint offsets estimated {j['estimated']} of {j['of']}" +
                         (f", error median {j['median']:.3f} deg, p95 {j['p95']:.3f}" if j["median"] is not None else ""))
        if extra:
            print(f"{level}: " + "; ".join(extra))
    def num(v, digits):
        return "none" if v is None else f"{v:.{digits}f}"  # every run of the level an input error

    for level, r in rows.items():
        print(f"| {level} | {r['runs']} ({r['input_errors']} exit 2) | {100 * r['success_rate']:.0f} % | "
              f"{100 * r['accepted_rate']:.0f} % | {100 * r['wrongly_accepted_rate']:.0f} % | "
              f"{num(r['translation_mm']['median'], 2)} / {num(r['translation_mm']['p95'], 1)} | "
              f"{num(r['rotation_deg']['median'], 3)} / {num(r['rotation_deg']['p95'], 2)} | "
              f"{ratio(r['actual_over_predicted'])} | {num(r['ms_median'], 0)} |")


if __name__ == "__main__":
    main()
