"""Benchmarks of the daemon (loopback only, bounded in count and time)."""
