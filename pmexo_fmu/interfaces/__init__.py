"""What users call: the Python API and the pmexo command."""
