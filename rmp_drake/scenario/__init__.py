"""Scenario files: the typed data model, safe YAML reading, value checks, load and save."""
