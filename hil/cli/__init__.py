"""The `hil` command line: one module per group of verbs; parsing here, work in the packages it calls."""
