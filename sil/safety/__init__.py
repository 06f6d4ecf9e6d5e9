"""What keeps a run's files safe: folders that are never overwritten, mixed or escaped
(:mod:`.rundir`), and signals that end a run the way Ctrl-C does (:mod:`.signals`)."""
