"""Benchmarks behind `handmap bench ...`: they print numbers; tests check only their shape and magnitude."""
