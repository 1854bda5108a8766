"""The generalised super-twisting law (README.md in this folder): Python reference, compiled kernel and gain
declarations."""
