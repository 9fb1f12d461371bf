"""Glue of the Makefile pipeline (lab data → calibration → database → models → maps).

Each step is a small command run by make (`python -m pipeline STEP ...`): it checks what it is given, writes
one file target, and records what the target was made from (input hashes, code version) in a sidecar
`<target>.provenance.json`. The physics stays in the packages; nothing here simulates.
"""
