"""What the vehicle sees: the Ping360 client (:mod:`.ping360_client`, the I/O edge and its
sans-I/O decoding), the log-odds occupancy grid of its echoes (:mod:`.occupancy`, pure numpy)."""
