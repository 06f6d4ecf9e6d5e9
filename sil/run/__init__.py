"""One run: the SIL loop (:mod:`.loop`), its streamed files (:mod:`.outputs`), the summary
figures (:mod:`.metrics`) and completing a killed run's folder (:mod:`.recover`)."""
