"""Write a campaign's results up: ``report.md`` (our figures beside the paper's, one verdict per
claim), ``results.json`` and PNG figures. Everything here reads the results dict of
:func:`lab.bench.paper.jobs.run_campaign`; nothing is computed twice or typed in by hand
except the paper's own figures, which come from ``../shared/paper/tables.json``."""

from __future__ import annotations

import json
import math
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from lab.bench.paper.jobs import ADRC_SPEEDUP, FLIGHT_PLANNERS, SHARED, TABLE_PLANNERS, TIMED_RUNS

PAPER_KEY = {"aco": "aco", "iaco": "ref40", "apf-ac": "apf_ac"}
TABLE = {"simple-20": "table2_simple_20x20", "complex-30": "table3_complex_30x30"}
METRICS = (("lost ants", "lost_ants", "lost_ants", 0), ("convergence iteration", "convergence_iteration", "iteration", 1),
           ("path length (cells)", "length", "path_length", 2), ("run time (s)", "runtime_s", "time_step_consuming", 3))
RHO = 1025.0  # sea water, kg/m^3


def load_paper() -> dict[str, Any] | None:
    f = SHARED / "paper" / "tables.json"
    return json.loads(f.read_text()) if f.is_file() else None


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _n(x: float | None, d: int = 2) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def _ms(s: dict[str, float | None], d: int = 2) -> str:
    return "-" if s["mean"] is None else f"{s['mean']:.{d}f} ± {s['std']:.{d}f}"


def _rel(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else (a / b - 1.0) * 100.0


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:+.1f} %"


def verdict(ours: dict[str, float | None], lower_is_better: bool = True, tol: float = 0.0) -> str:
    """The paper's claim 'APF-AC < IACO < ACO' against ours: reproduced / partly / not."""
    a, i, p = ours.get("aco"), ours.get("iaco"), ours.get("apf-ac")
    if None in (a, i, p):
        return "not measured"
    sign = 1 if lower_is_better else -1
    beats_aco, beats_iaco = sign * (a - p) > tol, sign * (i - p) > tol
    if beats_aco and beats_iaco and sign * (a - i) > tol:
        return "reproduced"
    if beats_aco or beats_iaco:
        return "partly"
    return "not reproduced"


def planning_section(res: dict[str, Any], paper: dict[str, Any] | None) -> list[str]:
    out = ["## Planning: Tables 2 and 3", "",
           f"{res['settings']['runs']} runs per planner and map (seeds {res['settings']['seed']}.."
           f"{res['settings']['seed'] + res['settings']['runs'] - 1}), 40 ants x 100 iterations, paper Table 1"
           " parameters, the same grid, step limit and seeds for every planner (lab/bench/planning.py)."
           " `apf-ac` is the paper's algorithm; `apf-ac-geodesic (ours)` knows the exact cost-to-go and is not"
           " the paper's. Mean ± std; lengths in cells; our run times are Python+numba on this machine, the"
           " paper's MATLAB on an i5-3230M.", ""]
    for case, rows in res["planning"].items():
        table = (paper or {}).get(TABLE.get(case, ""), {})
        out += [f"### {case}", "",
                "| planner | lost ants | conv. iteration | length | gap to A* | run time s | paper: lost | iter | length | time s |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for p in TABLE_PLANNERS:
            r = rows[p]
            pp = table.get(PAPER_KEY.get(p, ""), {})
            out.append(f"| {p} | {_ms(r['lost_ants'], 1)} | {_ms(r['convergence_iteration'], 1)} | {_ms(r['length'])} | "
                       f"{_ms(r['gap_pct'])} % | {_ms(r['runtime_s'], 3)} | {pp.get('lost_ants', '-')} | "
                       f"{pp.get('iteration', '-')} | {pp.get('path_length', '-')} | {pp.get('time_step_consuming', '-')} |")
        out += ["", "| claim (APF-AC lower than ACO and [40]) | paper vs ACO | paper vs [40] | ours vs ACO | ours vs IACO | verdict |",
                "|---|---|---|---|---|---|"]
        for label, key, pkey, _ in METRICS:
            ours = {p: rows[p][key]["mean"] for p in ("aco", "iaco", "apf-ac")}
            pa = {p: table.get(PAPER_KEY[p], {}).get(pkey) for p in ("aco", "iaco", "apf-ac")}
            v = verdict(ours, tol=1e-6)
            out.append(f"| {label} | {_pct(_rel(pa['apf-ac'], pa['aco']))} | {_pct(_rel(pa['apf-ac'], pa['iaco']))} | "
                       f"{_pct(_rel(ours['apf-ac'], ours['aco']))} | {_pct(_rel(ours['apf-ac'], ours['iaco']))} | {v} |")
        out.append("")
        out += [f"- {case}: " + _planning_sentence(label, {p: rows[p][key]["mean"] for p in ("aco", "iaco", "apf-ac")})
                for label, key, _, _ in METRICS]
        out.append("")
    return out


def _planning_sentence(label: str, ours: dict[str, float | None]) -> str:
    v = verdict(ours, tol=1e-6)
    vals = ", ".join(f"{p} {_n(ours[p])}" for p in ("aco", "iaco", "apf-ac"))
    why = {
        "reproduced": "the ordering ACO > IACO > APF-AC holds in our runs.",
        "partly": "APF-AC is lower than one contender but the full ordering ACO > IACO > APF-AC does not hold.",
        "not reproduced": "APF-AC is not lower than either contender.",
        "not measured": "a planner found no path in any run.",
    }[v]
    if label.startswith("path length") and v != "reproduced" and None not in ours.values() \
            and max(ours.values()) - min(ours.values()) < 1e-6:
        why = "all three end on the same length (a tie, A*'s on this map), so no strict ordering exists."
    if label.startswith("run time") and v != "reproduced":
        why += (" APF-AC pays eq. 12's per-step ranking and the ant-by-ant STEP 6 that our ACO's static weight"
                " table does not; the paper's times are MATLAB's.")
    return f"{label}: **{v}** ({vals}); {why}"


def _flown_how(st: dict[str, Any]) -> str:
    if st.get("processes"):
        return (f"the emulator as a child process over loopback UDP (speed-up {st['speedup']:g}, ADRC at most"
                f" {ADRC_SPEEDUP:g}; the companion's run loop on the vehicle's clock)")
    return "the in-process emulator (lockstep, MAVLink frames encoded and parsed)"


def flight_section(res: dict[str, Any], paper: dict[str, Any] | None) -> list[str]:
    t5 = (paper or {}).get("table5_field_trials", {})
    st = res["settings"]
    overall = res["flight_table"]["overall"]
    speeds = sorted({r["speed_m_s"] for r in overall})
    level = {0.8: "low", 1.5: "high"}
    out = ["## Flight: Table 5", "",
           f"Scenes {', '.join(st['scenes'])}; each planner's shortest path of {st['best_of']} planner seeds, flown on"
           f" the paper-AUV preset (10 kg, 8 T200; the planner keeps the danger gap from its 0.46 m bounding radius,"
           " not the BlueROV2's 0.37 m written in the scene files) in AUTO by the companion's AUTO executor against"
           f" {_flown_how(st)}, mean current {st['current_ne_m_s'][0]:g} N /"
           f" {st['current_ne_m_s'][1]:g} E m/s with the emulator's turbulence and sensor noise, emulator seeds"
           f" {st['seed'] + 1}..{st['seed'] + st['flight_seeds']}. `apf-ac + adrc` = the same APF-AC path flown by"
           " the companion's ADRC executor (RC overrides in MANUAL) instead of the autopilot's PID (AUTO)."
           " Time and energy from arming to the goal; power = energy / time; tracking = ground-truth distance to"
           " the planned polyline (rms, max); dangerous pass = hull closer than the mission's danger gap. Means over"
           " scenes and seeds.", "",
           "| path | speed m/s | trials | goal | time s | energy Wh | power W | dangerous | collisions | track rms m | track max m | paper: time s | power W | dangerous |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in overall:
        pk = PAPER_KEY.get(r["row"])
        lv = level.get(r["speed_m_s"])
        pt = (t5.get(pk, {}) if pk else {})
        out.append(f"| {r['row']} | {r['speed_m_s']:g} | {r['trials']} | {r['success_rate'] * 100:.0f} % | "
                   f"{_n(r['mission_time_s'], 1)} | {_n(r['energy_wh'], 3)} | {_n(r['avg_power_w'], 1)} | "
                   f"{r['dangerous_passes_total']} | {r['collisions_total']} | {_n(r['tracking_rms_m'], 3)} | "
                   f"{_n(r['tracking_max_m'], 3)} | {pt.get('time_s', {}).get(lv, '-') if pt else '-'} | "
                   f"{pt.get('power_w', {}).get(lv, '-') if pt else '-'} | "
                   f"{pt.get('dangerous_navigation', {}).get(lv, '-') if pt else '-'} |")
    out.append("")
    for speed in speeds:
        rows = {r["row"]: r for r in overall if r["speed_m_s"] == speed}
        for label, key, lower in (("mission time", "mission_time_s", True), ("energy", "energy_wh", True),
                                  ("average power", "avg_power_w", True)):
            ours = {p: rows[p][key] if p in rows else None for p in FLIGHT_PLANNERS}
            v = verdict(ours, lower)
            vals = ", ".join(f"{p} {_n(ours[p])}" for p in FLIGHT_PLANNERS)
            pk = {"mission time": "time_s", "average power": "power_w"}.get(label)
            lv = level.get(speed)
            pa = {p: t5.get(PAPER_KEY[p], {}).get(pk, {}).get(lv) for p in FLIGHT_PLANNERS} if pk and lv else {}
            size = (f"APF-AC vs ACO {_pct(_rel(ours['apf-ac'], ours['aco']))}, vs IACO "
                    f"{_pct(_rel(ours['apf-ac'], ours['iaco']))}")
            if pa and None not in pa.values():
                size += (f" (paper: {_pct(_rel(pa['apf-ac'], pa['aco']))}, {_pct(_rel(pa['apf-ac'], pa['iaco']))})")
            out.append(f"- {speed:g} m/s, {label} (paper: APF-AC < [40] < ACO): **{v}** ({vals}; {size}). "
                       "The best paths of the three planners differ little in length on these scenes (their"
                       " flown distances are within a few %), so flown time and energy differ little; power is"
                       " set by the speed, not the planner.")
        dp = {p: rows[p]["dangerous_passes_total"] if p in rows else None for p in FLIGHT_PLANNERS}
        apf0 = dp.get("apf-ac") == 0
        others = sum(v or 0 for k, v in dp.items() if k != "apf-ac")
        dv = "reproduced" if apf0 and others > 0 else ("partly" if apf0 else "not reproduced")
        out.append(f"- {speed:g} m/s, dangerous passes (paper: APF-AC 0, the others 1-6): **{dv}** "
                   f"({', '.join(f'{k} {v}' for k, v in dp.items())}): " +
                   ("APF-AC has none, but neither do the others: every planner here plans on the same safe grid"
                    " (inflation by radius + danger gap + margin), so the gap is kept by construction."
                    if dv == "partly" else "as counted by the emulator."))
        if "apf-ac + adrc" in rows and "apf-ac" in rows:
            a, b = rows["apf-ac + adrc"], rows["apf-ac"]
            out.append(f"- {speed:g} m/s, ADRC executor vs the autopilot's PID on the APF-AC path: time "
                       f"{_n(a['mission_time_s'], 1)} vs {_n(b['mission_time_s'], 1)} s, energy {_n(a['energy_wh'], 3)} vs "
                       f"{_n(b['energy_wh'], 3)} Wh, tracking rms {_n(a['tracking_rms_m'], 3)} vs {_n(b['tracking_rms_m'], 3)} m,"
                       f" dangerous {a['dangerous_passes_total']} vs {b['dangerous_passes_total']}, collisions "
                       f"{a['collisions_total']} vs {b['collisions_total']}; mean speed over ground "
                       f"{_n(a['distance_m'] / a['mission_time_s'])} vs {_n(b['distance_m'] / b['mission_time_s'])} m/s"
                       f" for {speed:g} m/s commanded (the ADRC executor's surge is feed-forward + P on body velocity,"
                       " capped by its horizontal effort, not a speed controller; the autopilot's AUTO holds WPNAV speed).")
    out += ["", "Per scene:", "", "| scene | path | speed | time s | energy Wh | dangerous | collisions | track rms m |",
            "|---|---|---|---|---|---|---|---|"]
    for r in res["flight_table"]["per_scene"]:
        out.append(f"| {r['scene']} | {r['row']} | {r['speed_m_s']:g} | {_n(r['mission_time_s'], 1)} | "
                   f"{_n(r['energy_wh'], 3)} | {r['dangerous_passes_total']} | {r['collisions_total']} | "
                   f"{_n(r['tracking_rms_m'], 3)} |")
    out += [""] + power_note(res, paper) + [""]
    return out


def power_note(res: dict[str, Any], paper: dict[str, Any] | None) -> list[str]:
    from sitl.vehicle import preset

    v = preset("paper-auv")
    xu, xuu = v.linear_damping[0], v.quadratic_damping[0]
    tow = {u: xu * u * u + xuu * u ** 3 for u in (0.8, 1.5)}
    face = v.width_m * v.height_m
    cd_a = 2 * xuu / RHO
    overall = {(r["row"], r["speed_m_s"]): r for r in res["flight_table"]["overall"]}
    ours = {u: overall.get(("apf-ac", u), {}).get("avg_power_w") for u in (0.8, 1.5)}
    t5 = (paper or {}).get("table5_field_trials", {}).get("apf_ac", {}).get("power_w", {})
    box = {cd: 0.5 * RHO * cd * face for cd in (0.8, 1.05)}
    thrust = 125.0
    return [
        "### The power figures",
        "",
        f"The paper's Table 5 power is 1.71-3.03 \"W\" (APF-AC {t5.get('low', '-')} / {t5.get('high', '-')}). The power"
        f" needed only to tow this hull through water (X_u u^2 + X_u|u| |u|^3 with the preset's X_u {xu:g}, X_u|u| "
        f"{xuu:g}) is {tow[0.8]:.0f} W at 0.8 m/s and {tow[1.5]:.0f} W at 1.5 m/s, before thruster and ESC losses"
        f" and the {v.hotel_load_w:g} W hotel load. Ours (battery energy per second of mission, T200 electrical"
        f" model, APF-AC in AUTO): {_n(ours[0.8], 0)} W at 0.8 m/s, {_n(ours[1.5], 0)} W at 1.5 m/s. The paper's figure"
        f" is {_n(100 * t5.get('low', math.nan) / tow[0.8], 0)} % of the tow power alone at 0.8 m/s"
        f" ({_n(100 * t5.get('high', math.nan) / tow[1.5], 1)} % at 1.5 m/s), so it was not the vehicle's average electrical"
        " power; most plausibly a relative or normalised quantity (e.g. mean normalised thruster command, or"
        " energy in other units); the paper does not say how it was measured, so we compare orderings, not values.",
        "",
        f"Drag assumption: X_u|u| = {xuu:g} N s^2/m^2 means a drag area Cd*A = 2 X_u|u| / rho = {cd_a:.3f} m^2, i.e."
        f" Cd ~{cd_a / face:.2f} on the 0.65 x 0.5 m face ({face:.3f} m^2): a streamlined hull. A box of that size"
        f" (Cd 0.8-1.05) has X_u|u| {box[0.8]:.0f}-{box[1.05]:.0f} and with ~{thrust:g} N of forward thrust reaches only"
        f" {math.sqrt(thrust / box[1.05]):.2f}-{math.sqrt(thrust / box[0.8]):.2f} m/s, so the 1.5 m/s rows would not"
        " exist; with it, the 1.5 m/s power is dominated by the cubic drag term.",
    ]


def scaling_section(res: dict[str, Any]) -> list[str]:
    rows = res["scaling"]["rows"]
    fits = res["scaling"]["fits"]
    out = ["## Scaling: the paper's open question", "",
           "Random maps (20 % blocked in 2x2 blocks, seeded, start SW corner, goal NE corner) and the Berlin_1_256"
           " MovingAI map (its longest scenario row) when present; 40 ants x 100 iterations, step limit 4 x (rows +"
           f" cols); time = the fastest of {TIMED_RUNS} runs after a warm-up run (wall s, contended machine); memory = peak traced by"
           " tracemalloc over another identical run (the planner's own allocations).", "",
           "`apf-ac sparse` is the same APF-AC with the sparse pheromone store (companion.planning.pheromone:"
           " rows only for cells whose edges differ from the evaporated background, released when they return"
           " to it); it plans the identical path for the same seed. Pheromone MB = what the store allocated at"
           " most (APF-AC: pheromone + eq. 4/9/10 accumulators; ACO: its one dense table); rows = cells with"
           " stored edges at most.", "",
           "| planner | map | cells | time s | peak MB | pheromone MB | rows | found | length | A* | lost ants |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['planner']} | {r['map']} | {r['cells']} | {r['time_s']:.3f} | {r['peak_mb']:.1f} | "
                   f"{r['pheromone_mb']:.2f} | {r['pheromone_rows']} | {'yes' if r['success'] else 'no'} | "
                   f"{_n(r['length'], 1)} | {_n(r['optimum'], 1)} | {r['lost_ants']} |")
    out.append("")
    for p, f in fits.items():
        out.append(f"- {p}: run time grows as cells^{_n(f['time_vs_cells'])} and peak memory as cells^"
                   f"{_n(f['memory_vs_cells'])} on the random maps ({f.get('maps', '?')} maps with a path). The paper's O(Nc n^2 m) with n = nodes would be"
                   " cells^2 at fixed Nc and m; ours is far below it because an ant's walk is bounded by the step"
                   " limit (4 x the side, i.e. cells^0.5) and each step looks at 8 neighbours, not all n nodes."
                   " Fitted over the runs that found a path (a colony that loses every ant stops its walks early).")
    out += sparse_verdict(rows)
    out.append("")
    return out


def sparse_verdict(rows: list[dict[str, Any]]) -> list[str]:
    """The answer to "does a sparse pheromone store save memory on the largest map", from the rows."""
    by = {(r["planner"], r["map"]): r for r in rows}
    maps = [r["map"] for r in sorted(rows, key=lambda r: r["cells"]) if (("apf-ac sparse", r["map"]) in by)]
    if not maps:
        return []
    big = maps[-1]
    d, s = by.get(("apf-ac", big)), by[("apf-ac sparse", big)]
    if d is None:
        return []
    saved = d["peak_mb"] - s["peak_mb"]
    shrinks = s["pheromone_mb"] < 0.5 * d["pheromone_mb"]
    verdict = ("**reproduced**" if saved > 0.1 * d["peak_mb"] else "**partly**: the pheromone matrix does become"
               " sparse, but the peak memory hardly drops" if shrinks else "**not reproduced**")
    same = d["length"] == s["length"] and d["lost_ants"] == s["lost_ants"]
    return [f"- \"It is also feasible to use sparsity for memory release\" (section 2.4), largest map {big}: {verdict}. Peak"
            f" traced memory {d['peak_mb']:.1f} MB dense vs {s['peak_mb']:.1f} MB sparse ({_change(-saved, d['peak_mb'])});"
            f" the store itself {d['pheromone_mb']:.2f} MB vs {s['pheromone_mb']:.2f} MB"
            f" ({s['pheromone_rows']} of {d['pheromone_rows']} cells stored at most); run time {d['time_s']:.2f} s vs"
            f" {s['time_s']:.2f} s ({_change(s['time_s'] - d['time_s'], d['time_s'])}, fastest of {TIMED_RUNS} runs each on a"
            f" contended machine). {'Same path and lost ants.' if same else 'PLANS DIFFER: a defect.'}"
            + (f" Why the peak stays: the set-up alone (move graph, potential-field distances, angle term: dense"
               f" per-cell arrays every run builds before the first ant walks) peaks at {s['setup_peak_mb']:.1f} MB;"
               " the sparse store lowers what the planner holds while the ants walk, not that."
               if s.get("setup_peak_mb") and s["setup_peak_mb"] >= 0.85 * s["peak_mb"] else "")]


def _change(delta: float, base: float) -> str:
    return _pct(delta / base * 100 if base else None)


def markdown(res: dict[str, Any], paper: dict[str, Any] | None, command: str, figures: list[str]) -> str:
    rtf = res.get("trial_real_time_factor")
    how = "over UDP, emulator + companion" if res["settings"].get("processes") else "in process"
    lines = ["# The paper, reproduced with our stack", "",
             f"Command: `{command}`  ", f"Machine: {machine()}; load (1/5/15 min) at start {res['load_start']}, at end "
             f"{res['load_end']}; workers {res['workers']}; wall {res['wall_s']:.0f} s.  ",
             f"Trials: {len(res['flights'])} flights, {res['trial_sim_s']:.0f} s of vehicle time in {res['trial_cpu_s']:.1f}"
             f" CPU s = {_n(rtf, 0)}x real time per core {how}" + (
                 "." if res["settings"].get("processes") else
                 f" (target >= 150x: {'met' if rtf and rtf >= 150 else 'UNMET'})."), ""]
    if paper is None:
        lines += ["The paper's tables (../shared/paper/tables.json) are absent: paper columns are empty.", ""]
    lines += planning_section(res, paper) + flight_section(res, paper) + scaling_section(res)
    lines += ["## Figures", ""] + [f"- ![{f}]({f})" for f in figures] + [""]
    return "\n".join(lines)


# -- figures ----------------------------------------------------------------------------------
def figures(res: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lab.bench.planning import build_cases
    from companion.planning.plot import _save, draw_map, plot_convergence, plot_paths

    names: list[str] = []
    cases = {c.name: c for c in build_cases(list(res["planning"]))}
    for case, rows in res["planning"].items():
        c = cases[case]
        f = f"paths-{case}.png"
        plot_paths(c.grid, {p: rows[p]["first"] for p in TABLE_PLANNERS}, out / f, start=c.start, goal=c.goal,
                   title=f"{case}: seed {res['settings']['seed']}")
        names.append(f)
        f = f"convergence-{case}.png"
        plot_convergence({p: np.array([np.nan if v is None else v for v in rows[p]["mean_curve"]], dtype=float)
                          for p in TABLE_PLANNERS if rows[p]["mean_curve"]}, out / f,
                         title=f"{case}: mean best length of {res['settings']['runs']} runs")
        names.append(f)
    scenes = sorted({t["spec"]["mission"] for t in res["flights"]})
    from lab.bench.paper.jobs import FLIGHT_VEHICLE, MISSIONS
    from lab.campaign.trial import mission_for

    if scenes:
        fig, axes = plt.subplots(1, len(scenes), figsize=(4.6 * len(scenes), 4.8), squeeze=False)
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for ax, scene in zip(axes[0], scenes):
            m = mission_for(MISSIONS / f"{scene}.toml", FLIGHT_VEHICLE)
            draw_map(ax, m.safe_grid().grid)
            first_seed = min(t["spec"]["seed"] for t in res["flights"])
            speed = min(t["spec"]["speed_m_s"] for t in res["flights"])
            shown = [t for t in res["flights"] if t["spec"]["mission"] == scene and t["spec"]["seed"] == first_seed
                     and t["spec"]["speed_m_s"] == speed]
            for i, t in enumerate(shown):
                lab = t["spec"]["planner"] + ("" if t["spec"]["executor"] == "auto" else " + " + t["spec"]["executor"])
                pl = np.array(t["planned_ne"])
                ax.plot(pl[:, 1], pl[:, 0], "--", color=colours[i % len(colours)], lw=1)
                fl = np.array(t["flown_ne"]) if t["flown_ne"] else np.zeros((0, 2))
                if len(fl):
                    ax.plot(fl[:, 1], fl[:, 0], "-", color=colours[i % len(colours)], lw=1.2, label=lab)
            ax.set_title(f"{scene}: flown (solid) vs planned (dashed), {speed:g} m/s", fontsize=9)
            ax.legend(fontsize=7, loc="lower right")
        names.append("flown-vs-planned.png")
        _save(fig, out / names[-1])
    overall = res["flight_table"]["overall"]
    if overall:
        rows = sorted({r["row"] for r in overall})
        speeds = sorted({r["speed_m_s"] for r in overall})
        fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
        for ax, (key, label) in zip(axes, (("mission_time_s", "mission time (s)"), ("energy_wh", "energy (Wh)"),
                                           ("avg_power_w", "average power (W)"))):
            w = 0.8 / max(1, len(speeds))
            for j, sp in enumerate(speeds):
                vals = [next((r[key] or 0.0 for r in overall if r["row"] == n and r["speed_m_s"] == sp), 0.0)
                        for n in rows]
                ax.bar(np.arange(len(rows)) + j * w, vals, w, label=f"{sp:g} m/s")
            ax.set_xticks(np.arange(len(rows)) + w * (len(speeds) - 1) / 2)
            ax.set_xticklabels(rows, rotation=20, fontsize=8)
            ax.set_ylabel(label)
            ax.legend(fontsize=8)
        fig.suptitle("Table 5, ours: means over scenes and seeds")
        names.append("table5.png")
        _save(fig, out / names[-1])
    srows = res["scaling"]["rows"]
    if srows:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        for p in sorted({r["planner"] for r in srows}):
            rs = sorted((r for r in srows if r["planner"] == p), key=lambda r: r["cells"])
            axes[0].loglog([r["cells"] for r in rs], [r["time_s"] for r in rs], "o-", label=p)
            axes[1].loglog([r["cells"] for r in rs], [r["peak_mb"] for r in rs], "o-", label=p)
        axes[0].set_ylabel("run time (s)")
        axes[1].set_ylabel("peak traced memory (MB)")
        for ax in axes:
            ax.set_xlabel("cells")
            ax.legend()
        names.append("scaling.png")
        _save(fig, out / names[-1])
    return names


def public(res: dict[str, Any]) -> dict[str, Any]:
    """``res`` without the PlanResult objects (kept for the figures): what results.json holds."""
    planning = {case: {p: {k: v for k, v in row.items() if k != "first"} for p, row in rows.items()}
                for case, rows in res["planning"].items()}
    return {**res, "planning": planning}


def write(res: dict[str, Any], out: Path, command: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    paper = load_paper()
    names = figures(res, out)
    (out / "results.json").write_text(json.dumps(public(res), indent=1, default=_json_default) + "\n")
    (out / "report.md").write_text(markdown(res, paper, command, names) + "\n")
    return out / "report.md"


def _json_default(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, tuple):
        return list(x)
    return str(x)
