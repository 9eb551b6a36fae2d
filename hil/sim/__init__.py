"""The in-process runner: the Python loop, the compiled loop and its controller, the offline session."""
