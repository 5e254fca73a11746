"""Benchmarks that are part of the product: ``jointscope bench detection``."""
