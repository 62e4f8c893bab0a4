"""mword-console application layer: command line, trial engine, sessions, console, reports."""
