"""Input/output: config schema validation, matrix syntax, result files."""
