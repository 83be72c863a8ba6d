"""Recording on the CCU: serial sources, raw logs, camera ground truth, importers."""
