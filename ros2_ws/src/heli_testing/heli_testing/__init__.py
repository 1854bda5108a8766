"""heli_testing: support for the tests and benchmarks (never imported by the product)."""
