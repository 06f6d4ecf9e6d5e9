"""The data of a run: the row recorder (:mod:`.recorder`), the columns derived from it
(:mod:`.derived`), and the files they are written to and read from, Parquet, Arrow IPC parts and
JSON (:mod:`.tables`)."""
