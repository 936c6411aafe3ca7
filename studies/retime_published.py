"""Re-time the published solution's tour with our robot's limits.

The published solution (``../shared/bpo24/paper_results/sol_edge_case.json``, task
base_opt/edge_case/mystic_field_hard_0, cost 9.70 s) moves along three straight joint segments, rest to
rest, through its three goal configurations, starting and ending at the last goal. This script

1. extracts the goal configurations at the ``goal2time`` marks,
2. measures the published segment durations from the trajectory (the intervals where the joint velocity
   is nonzero; the start and end are extrapolated linearly from the first and last moving samples, whose
   speed grows/decays at the constant path acceleration),
3. re-times the straight segments with the analytic rest-to-rest profile (``drake_bpo.pipeline.timing``) under
   our robot's limits (``Robot().limits``) and under the limits that reproduce the published profile
   (J3 0.9 rad/s², others 1.0 rad/s², 2.0 rad/s; MEASURED.md), with a 0.1 s dwell per goal, with and
   without the published 0.03 s at the start, and compares with the published 9.70 s.

Run: ``.venv/bin/python studies/retime_published.py [path/to/solution.json]``
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_bpo.model.robot import Robot
from drake_bpo.pipeline.timing import (joint_time_lower_bound, sample_cycle, straight_line_time, time_straight)

ROOT = Path(__file__).resolve().parents[1]
PUBLISHED = ROOT.parent / "shared" / "bpo24" / "paper_results" / "sol_edge_case.json"
DWELL = 0.1  # s per goal
START_DWELL = 0.03  # s at the start of the published trajectory
PUBLISHED_LIMITS = {"v_max": np.full(6, 2.0), "a_max": np.array([1.0, 1.0, 0.9, 1.0, 1.0, 1.0])}


@dataclass
class Published:
    t: np.ndarray  # s
    q: np.ndarray  # rad, (m, 6)
    dq: np.ndarray  # rad/s
    goal2time: dict[str, float]  # goal id -> s
    cost: float  # s


def load(path: Path) -> Published:
    raw = json.loads(path.read_text())
    tr = raw["trajectory"]
    return Published(np.asarray(tr["t"], float), np.asarray(tr["q"], float), np.asarray(tr["dq"], float),
                     {k: float(v) for k, v in tr["goal2time"].items()}, float(raw["cost"]))


def goal_configurations(sol: Published) -> tuple[list[str], np.ndarray]:
    """Goal ids in time order and the configuration at each goal2time mark [rad]."""
    ids = sorted(sol.goal2time, key=sol.goal2time.get)
    idx = [int(np.argmin(np.abs(sol.t - sol.goal2time[g]))) for g in ids]
    return ids, sol.q[idx]


def motion_intervals(sol: Published, eps: float = 1e-9) -> list[tuple[float, float]]:
    """(start, end) [s] of each interval of nonzero joint velocity, extrapolated to the instants where
    the speed |dq| reaches zero (it changes linearly in time at the start and end of a bang-bang
    profile)."""
    speed = np.linalg.norm(sol.dq, axis=1)
    moving = speed > eps
    out = []
    i = 0
    while i < len(moving):
        if not moving[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(moving) and moving[j + 1]:
            j += 1
        # first moving sample i: speed = a (t - t0), a from the next step
        a0 = (speed[i + 1] - speed[i]) / (sol.t[i + 1] - sol.t[i])
        a1 = (speed[j - 1] - speed[j]) / (sol.t[j] - sol.t[j - 1])
        out.append((sol.t[i] - speed[i] / a0, sol.t[j] + speed[j] / a1))
        i = j + 1
    return out


def max_deviation_from_line(sol: Published, start: float, end: float) -> float:
    """Largest distance [rad] of the published q from the straight line between its ends in [start, end]."""
    sel = (sol.t >= start) & (sol.t <= end)
    Q = sol.q[sel]
    a, b = Q[0], Q[-1]
    d = (b - a) / np.linalg.norm(b - a)
    rel = Q - a
    return float(np.max(np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)))


def main(path: Path = PUBLISHED) -> None:
    sol = load(path)
    ids, goals = goal_configurations(sol)
    print(f"published: {path.name}, cost {sol.cost:.3f} s, {len(sol.t)} samples, "
          f"goal2time {', '.join(f'{g}: {sol.goal2time[g]:.2f} s' for g in ids)}")
    print(f"  q(t=0) vs q at the last goal ({ids[-1]}): max |Δq| = {np.abs(sol.q[0] - goals[-1]).max():.1e} rad "
          f"-> the tour starts and ends at the last goal")
    intervals = motion_intervals(sol)
    pub = np.array([e - s for s, e in intervals])
    print(f"  motion intervals [s]: " + ", ".join(f"{s:.4f}-{e:.4f}" for s, e in intervals))
    print(f"  straightness: max deviation from the chord "
          + ", ".join(f"{max_deviation_from_line(sol, s, e):.1e}" for s, e in intervals) + " rad")
    # segment k: goal k-1 -> goal k (goal -1 = last goal)
    pairs = [(goals[k - 1], goals[k]) for k in range(len(goals))]
    names = [f"{ids[k - 1]} -> {ids[k]}" for k in range(len(ids))]

    ours = Robot().limits
    limit_sets = {"our robot (Robot().limits)": (ours.v_max, ours.a_max), "published-like (J3 0.9, others 1.0 rad/s², v 2.0)":
                  (PUBLISHED_LIMITS["v_max"], PUBLISHED_LIMITS["a_max"])}
    print(f"\nour robot's limits: v_max {ours.v_max} rad/s, a_max {ours.a_max} rad/s²")
    header = f"  {'segment':18s} {'published':>10s} {'ours':>9s} {'Δ':>8s} {'rel':>7s} {'per-joint bound':>16s}  binding"
    for label, (v, a) in limit_sets.items():
        print(f"\nlimits: {label}")
        print(header)
        times = []
        for name, (qa, qb), tp in zip(names, pairs, pub):
            T = straight_line_time(qa, qb, v, a)
            lb = joint_time_lower_bound(qa, qb, v, a)
            d = np.abs(qb - qa)
            binding = int(np.argmin(a / np.where(d > 0, d, np.nan)) + 1)
            times.append(T)
            print(f"  {name:18s} {tp:10.3f} {T:9.3f} {T - tp:+8.3f} {(T - tp) / tp:+7.1%} {lb:16.3f}  J{binding}")
        times = np.array(times)
        for start, tag in ((0.0, "without start dwell"), (START_DWELL, f"with {START_DWELL:.2f} s start dwell")):
            total = float(times.sum() + len(times) * DWELL + start)
            pub_total = float(pub.sum() + len(pub) * DWELL + start)
            print(f"  total ({tag}): {total:.3f} s vs published {sol.cost:.2f} s: {(total - sol.cost) / sol.cost:+.2%}"
                  f"  (published segments + the same dwells: {pub_total:.3f} s)")
        # the sampled cycle from our timing agrees with the closed form
        segs = [time_straight(qa, qb, type(ours)(ours.q_lower, ours.q_upper, v, a, ours.tau_max)) for qa, qb in pairs]
        cyc = sample_cycle(segs, ids, dwell=DWELL, time_step=0.01, start_dwell=START_DWELL)
        peak = np.abs(cyc.dq).max(axis=0)
        print(f"  sampled cycle: {len(cyc.t)} samples, duration {cyc.duration:.3f} s, goal2time "
              + ", ".join(f"{g}: {tt:.3f}" for g, tt in cyc.goal2time.items())
              + f"; peak |dq| {peak.max():.2f} rad/s (J{peak.argmax() + 1})")
        aligned = sample_cycle(segs, ids, dwell=DWELL, time_step=0.01, start_dwell=START_DWELL, align_to_step=True)
        print(f"  dwells lengthened to end on the 0.01 s grid (as the published ones do): duration "
              f"{aligned.duration:.2f} s, goal2time " + ", ".join(f"{g}: {tt:.2f}" for g, tt in aligned.goal2time.items())
              + f" (published {', '.join(f'{sol.goal2time[g]:.2f}' for g in ids)})")
        if label.startswith("published"):
            # compare the profiles sample by sample inside each published motion interval
            devs = []
            for seg, (s, e) in zip(segs, intervals):
                sel = (sol.t >= s) & (sol.t <= e)
                q, dq, _ = seg.sample(sol.t[sel] - s)
                devs.append((np.abs(q - sol.q[sel]).max(), np.abs(dq - sol.dq[sel]).max()))
            print("  published vs this profile inside each interval (max |Δq| rad, max |Δdq| rad/s): "
                  + ", ".join(f"({a:.1e}, {b:.1e})" for a, b in devs))


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("solution", type=Path, nargs="?", default=PUBLISHED,
                        help=f"a CoBRA solution with goal2time marks (default {PUBLISHED})")
    main(parser.parse_args().solution)
