"""Flights: log scoring, the flight model, plots of flown tracks, real ArduPlane SITL. Uses the
mission and mavlink layers."""
