"""Shared fixtures for the teaching tests."""

# Parameters that keep a teacher fast enough for the shared suite (e.g. a small
# simulation budget). Teachers not listed run with their defaults.
FAST_PARAMS: dict[str, dict] = {
    "pomcp": {"simulations": 100, "particles": 100},
    "oracle": {"simulations": 100},
}
