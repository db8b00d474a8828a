"""Floor 0: helpers every package may use (atomic files and safe names, safe YAML, CLI argument types, Ray).

Nothing here imports another package of this project (docs/development.md, "Layers").
"""
