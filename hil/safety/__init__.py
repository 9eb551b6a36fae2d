"""The plant adapter's safety: the arm/safe state machine, the per-period command rule, the arm query."""
