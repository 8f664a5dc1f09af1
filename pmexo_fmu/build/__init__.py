"""Building the FMUs: the Python FMUs' build and loader, the C controller's, every FMU brought up to date, and their validation."""
