"""A run into a folder: the folders, the metrics, the results files, the runner and the comparison of runs."""
