#!/usr/bin/env python3
"""Regenerate the avoidance figures of docs/results.md (needs matplotlib and a release hrc).

    cargo build --release -p launch --bin hrc
    python3 docs/figures/make_figures.py            # writes docs/figures/*.svg, prints tables

Figure 9 style snapshots A (02_hand_above_ee) and B (03_sudden_front) from `hrc sim --out`,
alpha against the hand's distance for a still hand, and the path's deflection against the
hand's distance, both from `hrc plan` (the planner open loop with shipped defaults).
"""
import csv, math, os, subprocess, sys, tempfile

import matplotlib

matplotlib.use("svg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
HRC = os.environ.get("HRC", os.path.join(ROOT, "target", "release", "hrc"))
OUT = os.path.dirname(os.path.abspath(__file__))
plt.rcParams.update({"svg.hashsalt": "hrc", "font.size": 9})  # reproducible SVG ids


def rows(path):
    return list(csv.DictReader(open(path)))


def vec(r, p, keys="xyz"):
    try:
        return [float(r[f"{p}{k}"]) for k in keys]
    except (ValueError, KeyError):
        return None


def sim(scenario):
    d = tempfile.mkdtemp()
    subprocess.run([HRC, "sim", "--scenario", os.path.join(ROOT, scenario), "--out", d],
                   check=True, capture_output=True)
    return rows(os.path.join(d, "trace.csv"))


def plan(obstacle=None):
    args = [HRC, "plan"] + (["--obstacle", ",".join(map(str, obstacle))] if obstacle else [])
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return list(csv.DictReader(out.splitlines()))


def snapshot(scenario, name, title):
    tr = sim(scenario)
    t = [float(r["t"]) for r in tr]
    ee = [vec(r, "ee_") for r in tr]
    sp_nominal = plan()  # the nominal path (no obstacle), same task
    hand = [vec(r, "hand_") for r in tr]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    a.plot([float(r["y"]) for r in sp_nominal], [float(r["z"]) for r in sp_nominal], "--",
           color="#555", label="nominal path")
    a.plot([p[1] for p in ee], [p[2] for p in ee], color="#1f77b4", label="EE (measured)")
    hy = [h[1] for h in hand if h and abs(h[0] - 0.55) < 0.3]
    hz = [h[2] for h in hand if h and abs(h[0] - 0.55) < 0.3]
    a.plot(hy, hz, ".", ms=2, color="#d62728", label="hand (true)")
    a.set(xlabel="y (m)", ylabel="z (m)", title=f"{title}: path, side view")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    a.legend(loc="lower left", fontsize=7)
    dist = [math.dist(e, h) if h else float("nan") for e, h in zip(ee, hand)]
    b.plot(t, [float(r["alpha"]) for r in tr], color="#ff7f0e", label="alpha")
    b.plot(t, [min(d, 1.0) for d in dist], color="#2ca02c", label="hand distance (m)")
    b.axhline(0.10, color="#d62728", lw=0.8, ls=":", label="safety distance")
    b.set(xlabel="t (s)", ylim=(0, 1.05), xlim=(0, 12), title=f"{title}: alpha and distance")
    b.grid(alpha=0.3)
    b.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(OUT, name))
    plt.close(fig)


def alpha_vs_distance():
    fig, ax = plt.subplots(figsize=(5, 3.4))
    for h, c in [(0.0, "#d62728"), (0.08, "#ff7f0e"), (0.12, "#2ca02c"), (0.20, "#1f77b4")]:
        hand = [0.55, 0.0, 0.30 + h]
        tr = plan(hand)
        pts = []
        for r in tr:
            d = math.dist(vec(r, "", "xyz"), hand)
            pts.append((d, float(r["alpha"])))
            if float(r["y"]) > 0.0 or float(r["alpha"]) == 0.0 and len(pts) > 4000:
                break
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color=c,
                label=f"hand {h * 100:.0f} cm above the path")
    ax.set(xlabel="distance from the setpoint to the hand (m)", ylabel="alpha", xlim=(0, 0.6),
           title="alpha while approaching a still hand")
    save(fig, ax, "alpha_vs_distance.svg")


def save(fig, ax, name):
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(OUT, name))
    plt.close(fig)


def deflection_vs_distance():
    nominal = [vec(r, "", "xyz") for r in plan()]
    table = []
    for h in [0.04, 0.06, 0.08, 0.10, 0.12, 0.15, 0.20, 0.25, 0.30]:
        hand = [0.55, 0.0, 0.30 + h]
        tr = plan(hand)
        pos = [vec(r, "", "xyz") for r in tr]
        defl = max(min(math.dist(p, q) for q in nominal[::10]) for p in pos[::20])
        dmin = min(math.dist(p, hand) for p in pos)
        amin = min(float(r["alpha"]) for r in tr)
        table.append((h, defl, dmin, amin, float(tr[-1]["t"])))
    fig, ax = plt.subplots(figsize=(5, 3.4))
    ax.plot([r[0] for r in table], [r[1] * 100 for r in table], "o-", label="largest deflection")
    ax.plot([r[0] for r in table], [r[2] * 100 for r in table], "s-", label="closest approach")
    ax.set(xlabel="hand height above the path (m)", ylabel="cm",
           title="deflection against the hand's distance")
    save(fig, ax, "deflection_vs_distance.svg")
    print("| hand above the path (m) | largest deflection (m) | closest approach (m) | min alpha | pass time (s) |")
    print("|---|---|---|---|---|")
    for h, d, m, a, t in table:
        print(f"| {h:.2f} | {d:.3f} | {m:.3f} | {a:.2f} | {t:.2f} |")


if __name__ == "__main__":
    if not os.path.exists(HRC):
        sys.exit(f"{HRC} not found: cargo build --release -p launch --bin hrc (or set HRC)")
    snapshot("sim_robot/scenarios/02_hand_above_ee.toml", "figure9_a.svg", "A (02, hand above)")
    snapshot("sim_robot/scenarios/03_sudden_front.toml", "figure9_b.svg", "B (03, hand ahead)")
    alpha_vs_distance()
    deflection_vs_distance()
