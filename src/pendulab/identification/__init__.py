"""Identification: parameters from test data and logs."""
