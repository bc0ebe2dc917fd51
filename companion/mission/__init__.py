"""Mission definitions (TOML files), MAVLink mission items, the mission protocol and exports."""
