"""Ground-station and research scripts: MAVLink and zenoh clients only."""
