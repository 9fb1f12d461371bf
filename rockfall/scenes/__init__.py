"""Bundled scenes: generators that write rasters and run configurations."""
