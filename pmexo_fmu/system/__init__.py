"""The loop: the loop table's rows, the scenarios, the controller's models and the plant assembled from the rows."""
