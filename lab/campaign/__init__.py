"""Trials of the paper campaign: a planner's route flown by the companion's executor against the
in-process emulator in lockstep (:mod:`lab.campaign.trial`). Knows both sides (companion and
sitl) by design; ``companion bench paper`` (:mod:`lab.bench.paper`) runs the jobs."""
