"""What a person looks at: the Rerun recording (:mod:`.recording`) and the figures
(:mod:`.figures`)."""
