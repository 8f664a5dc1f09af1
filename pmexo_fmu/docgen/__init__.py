"""The documentation written from the code: the FMU pages, the architecture page's import layers, docs/figures.json."""
