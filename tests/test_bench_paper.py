"""``companion bench paper``: the report's structure, its numbers from the runs, seeds, workers."""

from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor

import pytest
from cli_harness import run_cli
from sitl_harness import REPO

from lab.bench.paper.jobs import ADRC_SPEEDUP, Settings, _trial_record, flight_jobs, run_campaign, run_jobs
from lab.bench.paper.report import public

pytestmark = pytest.mark.timeout(600)  # whole campaigns: minutes under load, not a unit test's 120 s

TINY = dict(runs=2, best_of=1, flight_seeds=1, scenes=("scene-2",), speeds=(0.8,), sides=(20,), movingai=False)


def _numbers(res: dict) -> dict:
    """What must not depend on how the jobs ran: every table number (not times of the machine)."""
    p = public(res)
    planning = {case: {pl: {k: row[k] for k in ("lost_ants", "convergence_iteration", "length", "mean_curve")}
                       for pl, row in rows.items()} for case, rows in p["planning"].items()}
    flights = [{k: f[k] for k in ("spec", "mission_time_s", "energy_wh", "dangerous_passes", "collisions",
                                  "tracking_rms_m", "flown_ne")} for f in p["flights"]]
    # peak memory and times are measurements of the process and machine, not seeded results
    scaling = [{k: r[k] for k in ("planner", "map", "length", "lost_ants", "ant_steps")} for r in p["scaling"]["rows"]]
    return {"planning": planning, "best": p["best_paths"], "flights": flights, "scaling": scaling}


@pytest.fixture(scope="module")
def tiny_one():
    return run_campaign(Settings(**TINY), workers=1)


def test_a_process_pool_gives_the_same_results_as_one_process(tiny_one):
    pooled = run_campaign(Settings(**TINY), workers=2)
    assert _numbers(pooled) == _numbers(tiny_one)


def test_a_dask_cluster_gives_the_same_results_as_one_process(tiny_one):
    distributed = pytest.importorskip("distributed", reason="dask is the optional extra 'dask'")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        on_dask = run_campaign(Settings(**TINY), dask=client)
    assert _numbers(on_dask) == _numbers(tiny_one)


def test_another_seed_gives_other_numbers(tiny_one):
    other = run_campaign(Settings(**{**TINY, "seed": 1}), workers=1)
    a, b = _numbers(tiny_one), _numbers(other)
    assert a["planning"]["complex-30"]["aco"]["lost_ants"] != b["planning"]["complex-30"]["aco"]["lost_ants"]
    assert [f["energy_wh"] for f in a["flights"]] != [f["energy_wh"] for f in b["flights"]]


def test_a_process_campaign_flies_the_same_flights_as_processes_adrc_at_its_capped_speedup(tiny_one):
    lockstep = flight_jobs(Settings(**TINY), tiny_one["best_paths"])
    over_udp = flight_jobs(Settings(**TINY, processes=True, speedup=10.0), tiny_one["best_paths"])
    assert [j[0] for j in lockstep] == ["trial"] * 5 and [j[0] for j in over_udp] == ["trial-processes"] * 5
    assert [j[1] for j in over_udp] == [j[1] for j in lockstep]
    assert [(j[1].executor, j[2]) for j in over_udp] == [("auto", 10.0)] * 4 + [("adrc", ADRC_SPEEDUP)]


def test_processes_fly_the_same_flights_with_the_same_outcome(tiny_one):
    """--processes: AUTO flights as emulator children over UDP, two at once on a process pool, give
    the lockstep campaign's outcomes (tolerances: test_campaign_processes, which also flies AUTO and
    ADRC over UDP against lockstep; the campaign's ADRC job differs only in its speed-up, checked
    above). Two of the four AUTO paths (A* and APF-AC): the others are the same jobs on other
    paths, and each flight starts one more emulator child."""
    jobs = [j for j in flight_jobs(Settings(**TINY, processes=True), tiny_one["best_paths"])
            if j[1].executor == "auto" and j[1].planner in ("astar", "apf-ac")]
    with ProcessPoolExecutor(max_workers=2) as pool:
        over_udp = [_trial_record(r) for r in run_jobs(jobs, 2, pool=pool)]
    pairs = [(a, b) for a in public(tiny_one)["flights"] for b in over_udp if a["spec"] == b["spec"]]
    assert len(pairs) == 2
    for a, b in pairs:
        assert a["success"] and b["success"]
        assert b["mission_time_s"] == pytest.approx(a["mission_time_s"], rel=0.05)
        assert (b["collisions"], b["dangerous_passes"]) == (a["collisions"], a["dangerous_passes"])
        assert b["energy_wh"] == pytest.approx(a["energy_wh"], rel=0.05)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    # In process, one worker: the pool is the tiny campaign's test; a child process and two pool
    # workers would each import and load the kernels again (~3 s of CPU each).
    out = tmp_path_factory.mktemp("paper")
    proc = run_cli("bench", "paper", "--quick", "--out", str(out), "--workers", "1", cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, (out / "report.md").read_text(), json.loads((out / "results.json").read_text()), proc.stdout


def test_quick_writes_the_report_the_results_and_the_figures(quick):
    out, report, _, stdout = quick
    for section in ("## Planning: Tables 2 and 3", "### simple-20", "### complex-30", "## Flight: Table 5",
                    "### The power figures", "## Scaling: the paper's open question", "## Figures"):
        assert section in report
    for png in ("paths-simple-20.png", "convergence-complex-30.png", "flown-vs-planned.png", "table5.png",
                "scaling.png"):
        assert (out / png).stat().st_size > 1000 and f"({png})" in report
    assert "real time per core" in stdout and "load" in report


def test_every_paper_claim_gets_a_verdict(quick):
    _, report, _, _ = quick
    claims = [line for line in report.splitlines() if line.startswith("- ") and "**" in line]
    assert len(claims) >= 8 + 4  # 4 metrics x 2 maps, time/energy/power/dangerous at one speed
    assert all(any(v in c for v in ("**reproduced**", "**partly**", "**not reproduced**", "**not measured**"))
               for c in claims)


def test_the_report_numbers_are_the_runs_numbers(quick):
    _, report, res, _ = quick
    row = res["planning"]["complex-30"]["apf-ac"]
    assert f"{row['lost_ants']['mean']:.1f} ± {row['lost_ants']['std']:.1f}" in report
    fl = next(r for r in res["flight_table"]["overall"] if r["row"] == "apf-ac")
    assert f"| apf-ac | 0.8 | {fl['trials']} |" in report and f"{fl['energy_wh']:.3f}" in report
    energies = [f["energy_wh"] for f in res["flights"] if f["spec"]["planner"] == "apf-ac"
                and f["spec"]["executor"] == "auto"]
    assert fl["energy_wh"] == pytest.approx(sum(energies) / len(energies))
    assert all(f["sim_s"] > 0 and f["cpu_s"] > 0 for f in res["flights"])


def test_a_process_campaign_needs_a_finite_speedup():
    proc = run_cli("bench", "paper", "--processes", "--speedup", "inf", cwd=REPO)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--speedup must be a positive number" in proc.stderr


def test_bad_numbers_are_one_line_errors():
    proc = run_cli("bench", "paper", "--workers", "0", cwd=REPO)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--workers must be at least 1" in proc.stderr
