"""Test hosts (network namespaces), a delay relay, hostile inputs: for tests and benchmarks only."""
