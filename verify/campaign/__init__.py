"""Campaign files: the campaign's settings and types (:mod:`.model`), the identity of its runs
(:mod:`.identity`) and reading a TOML file into them (:mod:`.parsing`)."""
