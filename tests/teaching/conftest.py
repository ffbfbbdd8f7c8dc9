"""Shared fixtures for the teaching tests."""

# Parameters that keep a teacher fast enough for the shared suite (e.g. a small
# simulation budget). Teachers not listed run with their defaults.
FAST_PARAMS: dict[str, dict] = {
    "pomcp": {"simulations": 100, "particles": 100},
    "oracle": {"simulations": 100},
    # A schedule that moves within the tests' few blocks (blocks of 3; every curriculum there has 3 levels or more).
    "fixed": {"schedule": [[1, 6], [3, 9], [2, None]]},
}
