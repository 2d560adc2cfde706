"""Applications: the command line, the report, the paper's §4 reproduction, benchmarks, soaks and
tuning studies. Nothing below imports from here; docs/architecture.md draws the layers.
"""
