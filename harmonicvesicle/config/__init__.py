"""Configuration stage: parameters, scenes, TOML files. Imports only harmonicvesicle.errors and codegen.keys (stdlib only)."""
