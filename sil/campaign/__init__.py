"""Campaigns: sweep files (:mod:`.spec`), running them on a local pool or Ray (:mod:`.sweep`,
:mod:`.workers`) and their report (:mod:`.report`)."""
