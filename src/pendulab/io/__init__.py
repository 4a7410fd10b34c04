"""Reading what users write: TOML configuration with schema validation (:mod:`.config`), the matrix syntax
of ``--Q``/``--R`` and experiment files (:mod:`.matrices`), and CSV records with checked columns
(:mod:`.records`)."""
