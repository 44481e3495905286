"""Running a campaign: enumerate, execute and store (:mod:`.runner`), where runs execute
(:mod:`.workers`), one run of a point (:mod:`.point`) and its linksim steps (:mod:`.steps`)."""
