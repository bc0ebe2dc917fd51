"""MCAP logging (``recording``, not ``logging``: that would shadow the standard library).

:mod:`.recorder` writes a log in-process, :mod:`.process` writes it from a child process (what
``companion run`` uses, so routing pays ~1 us per frame), :mod:`.reader` is the one reader every
tool uses, :mod:`.export`, :mod:`.replay`, :mod:`.plots` and :mod:`.summary` are the tools.
"""
