"""The paper's comparison, reproducible: runs (:mod:`.runs`), tables (:mod:`.tables`) and
figures (:mod:`.figures`)."""
