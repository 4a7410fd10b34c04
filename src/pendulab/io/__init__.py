"""Reading what users write: TOML configuration with schema validation (:mod:`.config`), the matrix syntax
of ``--Q``/``--R`` and experiment files (:mod:`.matrices`), and CSV records with checked columns
(:mod:`.records`); and writing results whole (:mod:`.outputs`: atomic files, output folders with
their manifest, interrupts held while writing)."""
