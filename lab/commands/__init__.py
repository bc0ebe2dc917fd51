"""``companion`` sub-commands that start or embed the emulator (registered by entry point)."""
