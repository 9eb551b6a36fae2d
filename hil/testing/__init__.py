"""Test hosts (network namespaces) and a delay relay: for tests and benchmarks only."""
