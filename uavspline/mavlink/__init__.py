"""The vehicle side: MAVLink link, mission transfer, safe upload, parameters, telemetry logs,
the simulated vehicle and its test relays. Uses the mission layer."""
