"""Scenarios: the typed schema, timed events, profile files, and building a session's setup from them."""
