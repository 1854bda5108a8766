"""Control laws of the attitude controller, one folder each (Python reference, compiled kernel, gain
declarations, doc page)."""
