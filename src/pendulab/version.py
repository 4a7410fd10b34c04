"""The pendulab version: keys the generated-code cache and is written into every result and report."""

__version__ = "0.1.0"
