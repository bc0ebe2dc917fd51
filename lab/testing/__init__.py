"""Test tools that ship with the companion: a seeded UDP fault proxy and in-process fuzzing."""
