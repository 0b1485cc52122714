"""Mutation tests: each rule of the proof engine, broken on purpose, must be caught."""
