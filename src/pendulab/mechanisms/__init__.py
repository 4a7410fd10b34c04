"""Shipped mechanism files: ``<name>/mechanism.toml`` with its parameter sets beside it, in the format a
user's own mechanism file has (docs/mechanisms.md); registered as systems by :mod:`pendulab.systems`."""
