"""The lab: what knows both the companion and the emulator.

Benchmarks (``companion bench``), the paper campaign, the test tools (fault proxy, link cuts,
restarts, fuzzing), the emulator launcher (``lab.launch``, exec or fork) and the demo
(``companion demo``). The vehicle package (``companion``) imports none of it; its commands reach
``companion``'s command line through the ``companion.commands`` entry-point group (pyproject.toml).
"""
