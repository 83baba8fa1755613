"""Side-by-side benchmarks of railjax against peer continuation tools (issue 8).

Entry point: `python benchmarks/compare/run.py`. See README.md in this folder.
"""
